//! URDF → the core's plain `ModelData`, rendered as Rust source (`controller/src/ur10_data.rs`).
//!
//! Only what the dynamics need: the serial chain of revolute joints from the root link to
//! the tool0 link, each joint's origin, axis and limits, and the inertia of the links each
//! joint moves (children attached by fixed joints folded in). Numbers are kept as the URDF
//! writes them (`1.57079632679`, not pi/2) so that the model matches Pinocchio's.

use anyhow::{anyhow, bail, Context, Result};
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

/// One joint of the URDF, as written.
#[derive(Clone, Debug)]
pub struct UrdfJoint {
    pub name: String,
    pub kind: String,
    pub parent: String,
    pub child: String,
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
    pub axis: [f64; 3],
    pub effort: f64,
    pub velocity: f64,
    pub lower: f64,
    pub upper: f64,
}

/// A link's `<inertial>`, as written.
#[derive(Clone, Debug, Default)]
pub struct UrdfInertial {
    pub mass: f64,
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
    /// ixx, ixy, ixz, iyy, iyz, izz
    pub inertia: [f64; 6],
}

/// The parsed URDF: joints and link inertials.
#[derive(Clone, Debug)]
pub struct Urdf {
    pub name: String,
    pub joints: Vec<UrdfJoint>,
    pub inertials: HashMap<String, UrdfInertial>,
}

/// A movable joint and its merged body, ready for rendering.
#[derive(Clone, Debug)]
pub struct ChainJoint {
    pub joint: UrdfJoint,
    pub mass: f64,
    pub com: [f64; 3],
    pub inertia: [[f64; 3]; 3],
}

/// The serial chain the core uses.
#[derive(Clone, Debug)]
pub struct Chain {
    pub name: String,
    pub joints: Vec<ChainJoint>,
    pub tool0_xyz: [f64; 3],
    pub tool0_rpy: [f64; 3],
}

fn vec3(s: Option<&str>, what: &str) -> Result<[f64; 3]> {
    let Some(s) = s else { return Ok([0.0; 3]) };
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse::<f64>().with_context(|| format!("{what}: '{x}' is not a number"))).collect::<Result<_>>()?;
    if v.len() != 3 {
        bail!("{what}: expected 3 numbers, got {} in '{s}'", v.len());
    }
    Ok([v[0], v[1], v[2]])
}

fn num(node: roxmltree::Node, attr: &str, what: &str) -> Result<f64> {
    let s = node.attribute(attr).ok_or_else(|| anyhow!("{what}: missing attribute '{attr}'"))?;
    s.trim().parse::<f64>().with_context(|| format!("{what}.{attr}: '{s}' is not a number"))
}

/// Parses URDF text.
pub fn parse(text: &str) -> Result<Urdf> {
    let doc = roxmltree::Document::parse(text).context("URDF is not well-formed XML")?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        bail!("URDF root element is <{}>, expected <robot>", robot.tag_name().name());
    }
    let mut joints = Vec::new();
    let mut inertials = HashMap::new();
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => {
                let name = node.attribute("name").ok_or_else(|| anyhow!("<link> without name"))?.to_string();
                if let Some(inertial) = node.children().find(|n| n.has_tag_name("inertial")) {
                    let what = format!("link '{name}' inertial");
                    let mut ine = UrdfInertial::default();
                    for c in inertial.children().filter(|n| n.is_element()) {
                        match c.tag_name().name() {
                            "mass" => ine.mass = num(c, "value", &what)?,
                            "origin" => {
                                ine.xyz = vec3(c.attribute("xyz"), &format!("{what} origin xyz"))?;
                                ine.rpy = vec3(c.attribute("rpy"), &format!("{what} origin rpy"))?;
                            }
                            "inertia" => {
                                let mut v = [0.0; 6];
                                for (k, a) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"].iter().enumerate() {
                                    v[k] = num(c, a, &what)?;
                                }
                                ine.inertia = v;
                            }
                            _ => {}
                        }
                    }
                    inertials.insert(name, ine);
                }
            }
            "joint" => {
                let name = node.attribute("name").ok_or_else(|| anyhow!("<joint> without name"))?.to_string();
                let kind = node.attribute("type").unwrap_or("").to_string();
                let child_attr = |tag: &str| -> Result<String> {
                    node.children().find(|n| n.has_tag_name(tag)).and_then(|n| n.attribute("link")).map(str::to_string).ok_or_else(|| anyhow!("joint '{name}': missing <{tag} link=...>"))
                };
                let parent = child_attr("parent")?;
                let child = child_attr("child")?;
                let (mut xyz, mut rpy, mut axis) = ([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]);
                let (mut effort, mut velocity, mut lower, mut upper) = (0.0, 0.0, 0.0, 0.0);
                for c in node.children().filter(|n| n.is_element()) {
                    let what = format!("joint '{name}'");
                    match c.tag_name().name() {
                        "origin" => {
                            xyz = vec3(c.attribute("xyz"), &format!("{what} origin xyz"))?;
                            rpy = vec3(c.attribute("rpy"), &format!("{what} origin rpy"))?;
                        }
                        "axis" => axis = vec3(c.attribute("xyz"), &format!("{what} axis xyz"))?,
                        "limit" => {
                            effort = num(c, "effort", &what)?;
                            velocity = num(c, "velocity", &what)?;
                            lower = num(c, "lower", &what).unwrap_or(0.0);
                            upper = num(c, "upper", &what).unwrap_or(0.0);
                        }
                        _ => {}
                    }
                }
                joints.push(UrdfJoint { name, kind, parent, child, xyz, rpy, axis, effort, velocity, lower, upper });
            }
            _ => {}
        }
    }
    Ok(Urdf { name: robot.attribute("name").unwrap_or("robot").to_string(), joints, inertials })
}

fn rpy_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    rbfst_controller::model::rpy_to_rotation::<f64>(rpy)
}

/// A rigid body: mass, com and inertia about the com, in some frame.
#[derive(Clone, Copy)]
struct Body {
    m: f64,
    c: Vector3<f64>,
    i: Matrix3<f64>,
}

impl Body {
    fn from_inertial(ine: &UrdfInertial) -> Body {
        let [ixx, ixy, ixz, iyy, iyz, izz] = ine.inertia;
        let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let r = rpy_matrix(ine.rpy);
        let i = if ine.rpy == [0.0; 3] { local } else { r * local * r.transpose() };
        Body { m: ine.mass, c: Vector3::from(ine.xyz), i }
    }
    /// This body seen from a parent frame in which its frame has rotation `r` and origin `t`.
    fn moved(&self, r: &Matrix3<f64>, t: &Vector3<f64>) -> Body {
        Body { m: self.m, c: r * self.c + t, i: r * self.i * r.transpose() }
    }
    fn merged(&self, o: &Body) -> Body {
        let m = self.m + o.m;
        if m == 0.0 {
            return Body { m: 0.0, c: Vector3::zeros(), i: Matrix3::zeros() };
        }
        if o.m == 0.0 && o.i == Matrix3::zeros() {
            return *self;
        }
        let c = (self.c * self.m + o.c * o.m) / m;
        let steiner = |b: &Body| {
            let d = b.c - c;
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.m
        };
        Body { m, c, i: self.i + o.i + steiner(self) + steiner(o) }
    }
}

/// Extracts the serial chain from `root` to `tip` (the tool0 link): movable joints with their
/// merged bodies and the tool placement. Errors name the link or joint at fault.
pub fn chain(urdf: &Urdf, tip: &str) -> Result<Chain> {
    let by_child: HashMap<&str, &UrdfJoint> = urdf.joints.iter().map(|j| (j.child.as_str(), j)).collect();
    // Walk from the tip to the root.
    let mut path = Vec::new();
    let mut link = tip;
    while let Some(j) = by_child.get(link) {
        path.push(*j);
        link = &j.parent;
    }
    path.reverse();
    let movable: Vec<&UrdfJoint> = path.iter().copied().filter(|j| j.kind != "fixed").collect();
    for j in &movable {
        if j.kind != "revolute" && j.kind != "continuous" {
            bail!("joint '{}' is of type '{}': only revolute joints are supported", j.name, j.kind);
        }
    }
    if movable.len() != rbfst_controller::NJ {
        bail!("chain to '{tip}' has {} movable joints, the core expects {}", movable.len(), rbfst_controller::NJ);
    }
    // Bodies moved by each joint: its child link plus every link attached to it by fixed joints
    // (not on the way to the tip only: any fixed descendant).
    let mut joints = Vec::new();
    for j in &movable {
        let mut body = urdf.inertials.get(&j.child).map(Body::from_inertial).unwrap_or(Body { m: 0.0, c: Vector3::zeros(), i: Matrix3::zeros() });
        // Fixed children, depth first, with their placements composed.
        let mut stack: Vec<(String, Matrix3<f64>, Vector3<f64>)> = vec![(j.child.clone(), Matrix3::identity(), Vector3::zeros())];
        while let Some((l, r, t)) = stack.pop() {
            for fj in urdf.joints.iter().filter(|x| x.parent == l && x.kind == "fixed") {
                let rr = r * rpy_matrix(fj.rpy);
                let tt = r * Vector3::from(fj.xyz) + t;
                if let Some(ine) = urdf.inertials.get(&fj.child) {
                    body = body.merged(&Body::from_inertial(ine).moved(&rr, &tt));
                }
                stack.push((fj.child.clone(), rr, tt));
            }
        }
        let mut inertia = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                inertia[r][c] = body.i[(r, c)];
            }
        }
        joints.push(ChainJoint { joint: (*j).clone(), mass: body.m, com: body.c.into(), inertia });
    }
    // Fixed joints after the last movable one, up to the tip.
    let last = path.iter().rposition(|j| j.kind != "fixed").unwrap();
    let tail = &path[last + 1..];
    let (tool0_xyz, tool0_rpy) = match tail {
        [] => ([0.0; 3], [0.0; 3]),
        [one] => (one.xyz, one.rpy),
        _ => bail!("more than one fixed joint between the last joint and '{tip}': compose them first"),
    };
    Ok(Chain { name: urdf.name.clone(), joints, tool0_xyz, tool0_rpy })
}

fn f(x: f64) -> String {
    // Shortest representation that round-trips exactly.
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn a3(v: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", f(v[0]), f(v[1]), f(v[2]))
}

/// Renders the chain as the Rust source of `controller/src/ur10_data.rs`.
pub fn render(chain: &Chain, source: &str, sha256: &str) -> String {
    let mut s = String::new();
    s.push_str("//! GENERATED by `rbfst gen-model` from the URDF: do not edit by hand.\n");
    s.push_str(&format!("//! Source: `{source}` (SHA-256 {sha256}).\n"));
    s.push_str("//! Regenerate: `cargo run -p rbfst-tools --bin rbfst -- gen-model --urdf data/ur10.urdf --out controller/src/ur10_data.rs`.\n");
    s.push_str("//! A test (tools/tests/model_data.rs) checks that this file equals what the URDF says.\n\n");
    s.push_str("use crate::model::{JointData, ModelData};\n\n");
    s.push_str(&format!("/// The `{}` chain from its URDF, tool frame `tool0`.\n", chain.name));
    s.push_str("pub const UR10: ModelData = ModelData {\n");
    s.push_str(&format!("    name: {:?},\n", chain.name));
    s.push_str("    joints: [\n");
    for cj in &chain.joints {
        let j = &cj.joint;
        s.push_str("        JointData {\n");
        s.push_str(&format!("            name: {:?},\n", j.name));
        s.push_str(&format!("            origin_xyz: {},\n", a3(&j.xyz)));
        s.push_str(&format!("            origin_rpy: {},\n", a3(&j.rpy)));
        s.push_str(&format!("            axis: {},\n", a3(&j.axis)));
        s.push_str(&format!("            effort_limit: {},\n", f(j.effort)));
        s.push_str(&format!("            velocity_limit: {},\n", f(j.velocity)));
        s.push_str(&format!("            position_limit: [{}, {}],\n", f(j.lower), f(j.upper)));
        s.push_str(&format!("            mass: {},\n", f(cj.mass)));
        s.push_str(&format!("            com: {},\n", a3(&cj.com)));
        s.push_str(&format!("            inertia: [{}, {}, {}],\n", a3(&cj.inertia[0]), a3(&cj.inertia[1]), a3(&cj.inertia[2])));
        s.push_str("        },\n");
    }
    s.push_str("    ],\n");
    s.push_str(&format!("    tool0_xyz: {},\n", a3(&chain.tool0_xyz)));
    s.push_str(&format!("    tool0_rpy: {},\n", a3(&chain.tool0_rpy)));
    s.push_str("};\n");
    s
}

/// Renders the chain's joint kinds as the source of a kernels-crate file
/// (`controller/kernels/src/chains/<name>_kinds.rs`): per joint its axis (0, 1, 2 for x, y, z
/// of its frame, classified as the core's `JointFrame::classify` does) and which components of
/// its translation are non-zero, for `rbfst_kernels::unrolled_chain!`. An error when a joint is
/// not about a coordinate axis of its frame (the unrolled passes need the plane rotation).
pub fn render_kinds(chain: &Chain, source: &str, sha256: &str) -> Result<String> {
    use rbfst_controller::model::{rpy_to_rotation, JointFrame};
    let mut kinds = Vec::new();
    for cj in &chain.joints {
        let j = &cj.joint;
        let axis = nalgebra::Vector3::new(j.axis[0], j.axis[1], j.axis[2]);
        let k = match JointFrame::classify(&rpy_to_rotation::<f64>(j.rpy), &axis) {
            JointFrame::X { .. } => 0,
            JointFrame::Y { .. } => 1,
            JointFrame::Z { .. } => 2,
            JointFrame::General => anyhow::bail!("joint '{}': axis {:?} with rpy {:?} is not about a coordinate axis of its frame: no unrolled chain", j.name, j.axis, j.rpy),
        };
        let mask: u8 = (0..3).map(|c| ((j.xyz[c] != 0.0) as u8) << c).sum();
        kinds.push((k, mask));
    }
    let n = kinds.len();
    let fwd: Vec<String> = kinds.iter().enumerate().map(|(i, (k, m))| format!("({i}, {k}, {m:#05b})")).collect();
    let bwd: Vec<String> = kinds.iter().enumerate().rev().map(|(i, (k, m))| format!("({i}, {k}, {m:#05b}, {})", if i == 1 { kinds[0].0 } else { 3 })).collect();
    let name = &chain.name;
    let mut s = String::new();
    s.push_str("//! GENERATED by `rbfst gen-model` from the URDF: do not edit by hand.\n");
    s.push_str(&format!("//! Source: `{source}` (SHA-256 {sha256}), {n} joints.\n"));
    s.push_str(&format!(
        "//! Regenerate: `cargo run -p rbfst-tools --bin rbfst -- gen-model --urdf data/ur10.urdf --out controller/src/ur10_data.rs --kinds controller/kernels/src/chains/{name}_kinds.rs`.\n"
    ));
    s.push_str("//! A test (tools/tests/model_data.rs) checks that this file equals what the URDF says.\n\n");
    s.push_str("crate::unrolled_chain! {\n");
    s.push_str(&format!("    /// The `{name}` chain's joint kinds: (joint, axis, translation mask[, PARENT_K]).\n"));
    s.push_str(&format!("    {name},\n"));
    s.push_str(&format!("    forward [{}],\n", fwd.join(", ")));
    s.push_str(&format!("    backward [{}]\n", bwd.join(", ")));
    s.push_str("}\n");
    Ok(s)
}

/// SHA-256 of a byte string (hex), to stamp the generated file with its source.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}
