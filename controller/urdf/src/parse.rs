//! URDF XML (roxmltree) to [`Urdf`]: links with their `<inertial>`, joints with their type,
//! origin, axis and `<limit>`, numbers as written. Only the format is checked here; what the
//! core can model is [`crate::chain`]'s business.

use crate::ParseError;

/// An `<origin xyz rpy>`: translation, m, and roll-pitch-yaw, rad (R = Rz(y) Ry(p) Rx(r)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Origin {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub rpy: [f64; 3],
}

/// A URDF joint type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// A hinge with position limits.
    Revolute,
    /// A hinge without position limits.
    Continuous,
    /// Rigid.
    Fixed,
    /// A slider.
    Prismatic,
    /// Six degrees of freedom.
    Floating,
    /// Three degrees of freedom in a plane.
    Planar,
}

impl JointKind {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "fixed" => JointKind::Fixed,
            "prismatic" => JointKind::Prismatic,
            "floating" => JointKind::Floating,
            "planar" => JointKind::Planar,
            _ => return None,
        })
    }
}

/// A joint's `<limit>`: effort, N m; velocity, rad/s; position, rad (absent ones `None`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Limit {
    /// `effort`, N m.
    pub effort: Option<f64>,
    /// `velocity`, rad/s.
    pub velocity: Option<f64>,
    /// `lower`, rad.
    pub lower: Option<f64>,
    /// `upper`, rad.
    pub upper: Option<f64>,
}

/// One `<joint>`, as written.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfJoint {
    /// `name`.
    pub name: String,
    /// `type`.
    pub kind: JointKind,
    /// `<parent link>`.
    pub parent: String,
    /// `<child link>`.
    pub child: String,
    /// `<origin>` (identity when absent).
    pub origin: Origin,
    /// `<axis xyz>` (`1 0 0` when absent, as the URDF format says).
    pub axis: [f64; 3],
    /// `<limit>`, when present.
    pub limit: Option<Limit>,
}

/// A link's `<inertial>`: mass, kg; centre of mass and principal frame (`<origin>`) in the
/// link frame; inertia about the centre of mass in that frame, kg m^2.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inertial {
    /// `<mass value>`, kg.
    pub mass: f64,
    /// `<origin>` of the inertia frame in the link frame.
    pub origin: Origin,
    /// `ixx ixy ixz iyy iyz izz`, kg m^2.
    pub inertia: [f64; 6],
}

/// One `<link>`.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfLink {
    /// `name`.
    pub name: String,
    /// `<inertial>`, when present (a link without one carries no mass).
    pub inertial: Option<Inertial>,
}

/// A parsed URDF: the robot's name, its links and joints in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Urdf {
    /// `<robot name>`.
    pub name: String,
    /// Links.
    pub links: Vec<UrdfLink>,
    /// Joints.
    pub joints: Vec<UrdfJoint>,
}

fn field(element: &str, problem: String) -> ParseError {
    ParseError::Field { element: element.to_string(), problem }
}

/// A finite number; the error names the element, the attribute and the text.
fn number(element: &str, attr: &str, text: &str) -> Result<f64, ParseError> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(field(element, format!("'{attr}' is '{text}', expected a finite number"))),
    }
}

fn required(node: roxmltree::Node, element: &str, attr: &str) -> Result<f64, ParseError> {
    let text = node.attribute(attr).ok_or_else(|| field(element, format!("missing attribute '{attr}'")))?;
    number(element, attr, text)
}

fn optional(node: roxmltree::Node, element: &str, attr: &str) -> Result<Option<f64>, ParseError> {
    node.attribute(attr).map(|t| number(element, attr, t)).transpose()
}

/// Three finite numbers (zeros when the attribute is absent, as the URDF format says).
fn triple(node: roxmltree::Node, element: &str, attr: &str, absent: [f64; 3]) -> Result<[f64; 3], ParseError> {
    let Some(text) = node.attribute(attr) else { return Ok(absent) };
    let parts: Vec<&str> = text.split_whitespace().collect();
    if parts.len() != 3 {
        return Err(field(element, format!("'{attr}' is '{text}', expected 3 numbers")));
    }
    let mut v = [0.0; 3];
    for (k, p) in parts.iter().enumerate() {
        v[k] = number(element, attr, p)?;
    }
    Ok(v)
}

fn child<'a>(node: roxmltree::Node<'a, 'a>, tag: &str) -> Option<roxmltree::Node<'a, 'a>> {
    node.children().find(|n| n.has_tag_name(tag))
}

fn origin(node: Option<roxmltree::Node>, element: &str) -> Result<Origin, ParseError> {
    let Some(o) = node else { return Ok(Origin::default()) };
    let element = format!("{element} <origin>");
    Ok(Origin { xyz: triple(o, &element, "xyz", [0.0; 3])?, rpy: triple(o, &element, "rpy", [0.0; 3])? })
}

fn name_of(node: roxmltree::Node, tag: &str) -> Result<String, ParseError> {
    node.attribute("name").map(str::to_string).ok_or_else(|| field(&format!("<{tag}>"), "missing attribute 'name'".into()))
}

fn inertial(node: roxmltree::Node, link: &str) -> Result<Inertial, ParseError> {
    let element = format!("link '{link}' <inertial>");
    let mass = child(node, "mass").ok_or_else(|| field(&element, "missing <mass>".into()))?;
    let inertia = child(node, "inertia").ok_or_else(|| field(&element, "missing <inertia>".into()))?;
    let mut i = [0.0; 6];
    for (k, a) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"].iter().enumerate() {
        i[k] = required(inertia, &format!("{element} <inertia>"), a)?;
    }
    Ok(Inertial { mass: required(mass, &format!("{element} <mass>"), "value")?, origin: origin(child(node, "origin"), &element)?, inertia: i })
}

fn joint(node: roxmltree::Node) -> Result<UrdfJoint, ParseError> {
    let name = name_of(node, "joint")?;
    let element = format!("joint '{name}'");
    let type_text = node.attribute("type").unwrap_or("");
    let kind = JointKind::parse(type_text).ok_or_else(|| field(&element, format!("type is '{type_text}', expected revolute, continuous, fixed, prismatic, floating or planar")))?;
    let link = |tag: &str| -> Result<String, ParseError> { child(node, tag).and_then(|n| n.attribute("link")).map(str::to_string).ok_or_else(|| field(&element, format!("missing <{tag} link=...>"))) };
    let (parent, child_link) = (link("parent")?, link("child")?);
    let axis = match child(node, "axis") {
        Some(a) => triple(a, &format!("{element} <axis>"), "xyz", [1.0, 0.0, 0.0])?,
        None => [1.0, 0.0, 0.0],
    };
    let limit = match child(node, "limit") {
        Some(l) => {
            let e = format!("{element} <limit>");
            Some(Limit { effort: optional(l, &e, "effort")?, velocity: optional(l, &e, "velocity")?, lower: optional(l, &e, "lower")?, upper: optional(l, &e, "upper")? })
        }
        None => None,
    };
    Ok(UrdfJoint { name, kind, parent, child: child_link, origin: origin(child(node, "origin"), &element)?, axis, limit })
}

/// Parses URDF text. Errors name the element and attribute at fault.
pub fn parse(text: &str) -> Result<Urdf, ParseError> {
    let doc = roxmltree::Document::parse(text)?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(ParseError::NotARobot(robot.tag_name().name().to_string()));
    }
    let mut urdf = Urdf { name: robot.attribute("name").unwrap_or("robot").to_string(), links: Vec::new(), joints: Vec::new() };
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => {
                let name = name_of(node, "link")?;
                let inertial = child(node, "inertial").map(|i| inertial(i, &name)).transpose()?;
                urdf.links.push(UrdfLink { name, inertial });
            }
            "joint" => urdf.joints.push(joint(node)?),
            _ => {}
        }
    }
    Ok(urdf)
}
