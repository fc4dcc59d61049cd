//! A parsed URDF to the serial chain the core models: six revolute joints from the root link
//! to `tool0`, fixed joints merged the way Pinocchio's URDF parser merges them (a fixed
//! joint's child body joins its moving parent's body, its placement the next joint's).

use crate::body::{check_physical, compose, Body};
use crate::parse::{JointKind, Origin, Urdf, UrdfJoint};
use crate::ChainError;
use rbfst_controller::model::{JointData, ModelData};
use rbfst_controller::{Model, NJ};
use std::collections::{HashMap, HashSet};

/// The tool frame the chain ends at, when the URDF has a link of that name.
pub const TOOL_LINK: &str = "tool0";

/// One moving joint and the rigid body it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainJoint {
    /// URDF joint name.
    pub name: String,
    /// `continuous` (no position limits) rather than `revolute`.
    pub continuous: bool,
    /// The joint as the core's plain data (its `name` left empty: the core's is `'static`).
    /// `origin_xyz`/`origin_rpy`: the placement in the previous moving joint's frame (the
    /// root link's for the first), the joint's `<origin>` composed with the fixed joints before
    /// it; `axis` a unit vector; `position_limit` `[-inf, inf]` for a continuous joint.
    pub data: JointData,
}

impl ChainJoint {
    /// The placement in the previous moving joint's frame.
    pub fn origin(&self) -> Origin {
        Origin { xyz: self.data.origin_xyz, rpy: self.data.origin_rpy }
    }
}

/// The serial chain: the owned counterpart of the core's [`ModelData`].
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// URDF robot name.
    pub name: String,
    /// Moving joints from the base outwards.
    pub joints: [ChainJoint; NJ],
    /// The tool link (`tool0`, or the last moving joint's child when the URDF has none).
    pub tip: String,
    /// Placement of the tool link in the last joint's frame.
    pub tool0: Origin,
}

impl Chain {
    /// The core's model of this chain with the given armature per joint, kg m^2, built by
    /// [`Model::from_data`] (the same arithmetic as the generated UR10's). Not real-time relevant.
    pub fn model(&self, armature_kgm2: [f64; NJ]) -> Model<f64> {
        Model::from_data(&self.model_data(), armature_kgm2)
    }

    /// The chain as the core's plain data, names left empty (they are `'static` there; the
    /// chain keeps them).
    pub fn model_data(&self) -> ModelData {
        let joints = self.joints.each_ref().map(|j| j.data);
        ModelData { name: "", joints, tool0_xyz: self.tool0.xyz, tool0_rpy: self.tool0.rpy }
    }
}

fn joint_err(j: &UrdfJoint, problem: String) -> ChainError {
    ChainError::Joint { joint: j.name.clone(), problem }
}

/// Every link named once, every joint between known links, every link the child of at most
/// one joint, one root, every link with a rigid-body inertial. Returns the root's name.
fn check_tree(urdf: &Urdf) -> Result<String, ChainError> {
    let mut links = HashSet::new();
    for l in &urdf.links {
        if !links.insert(l.name.as_str()) {
            return Err(ChainError::Link { link: l.name.clone(), problem: "defined twice".into() });
        }
        if let Some(ine) = &l.inertial {
            check_physical(ine).map_err(|problem| ChainError::Link { link: l.name.clone(), problem })?;
        }
    }
    let mut children = HashSet::new();
    for j in &urdf.joints {
        for l in [&j.parent, &j.child] {
            if !links.contains(l.as_str()) {
                return Err(joint_err(j, format!("names link '{l}', which the URDF does not define")));
            }
        }
        if !children.insert(j.child.as_str()) {
            return Err(ChainError::Link { link: j.child.clone(), problem: format!("is the child of more than one joint (again of '{}')", j.name) });
        }
    }
    let roots: Vec<&str> = urdf.links.iter().map(|l| l.name.as_str()).filter(|l| !children.contains(l)).collect();
    match roots.as_slice() {
        [root] => Ok(root.to_string()),
        [] => Err(ChainError::Tree("no root link: the joints form a cycle".into())),
        many => Err(ChainError::Tree(format!("{} root links ({}), expected one tree", many.len(), many.join(", ")))),
    }
}

/// The joints from the root to `tip`, in order.
fn path_to<'a>(urdf: &'a Urdf, by_child: &HashMap<&str, &'a UrdfJoint>, root: &str, tip: &str) -> Result<Vec<&'a UrdfJoint>, ChainError> {
    let mut path = Vec::new();
    let mut link = tip;
    while link != root {
        let j = by_child.get(link).ok_or_else(|| ChainError::Link { link: link.to_string(), problem: "is not connected to the root".into() })?;
        if path.len() > urdf.joints.len() {
            return Err(ChainError::Tree("the joints form a cycle".into()));
        }
        path.push(*j);
        link = &j.parent;
    }
    path.reverse();
    Ok(path)
}

/// A moving joint's unit axis and limits.
struct Hinge {
    axis: [f64; 3],
    effort_nm: f64,
    velocity_rad_s: f64,
    position_rad: [f64; 2],
}

/// A moving joint's unit axis and limits, checked.
fn hinge(j: &UrdfJoint) -> Result<Hinge, ChainError> {
    let kind = j.kind;
    let n = (j.axis[0] * j.axis[0] + j.axis[1] * j.axis[1] + j.axis[2] * j.axis[2]).sqrt();
    if n <= 1e-9 {
        return Err(joint_err(j, format!("axis {:?} has no direction", j.axis)));
    }
    let axis = if n == 1.0 { j.axis } else { j.axis.map(|a| a / n) };
    let l = j.limit.ok_or_else(|| joint_err(j, "has no <limit>: its effort (N m) and velocity (rad/s) limits are needed".into()))?;
    let positive = |v: Option<f64>, what: &str| match v {
        Some(x) if x > 0.0 => Ok(x),
        Some(x) => Err(joint_err(j, format!("<limit> {what} is {x}, expected > 0"))),
        None => Err(joint_err(j, format!("<limit> has no '{what}'"))),
    };
    let (effort, velocity) = (positive(l.effort, "effort")?, positive(l.velocity, "velocity")?);
    let position = match (kind, l.lower, l.upper) {
        (JointKind::Continuous, _, _) => [f64::NEG_INFINITY, f64::INFINITY],
        (_, Some(lo), Some(hi)) if lo < hi => [lo, hi],
        (_, Some(lo), Some(hi)) => return Err(joint_err(j, format!("<limit> lower {lo} rad is not below upper {hi} rad"))),
        _ => return Err(joint_err(j, "a revolute joint needs <limit> 'lower' and 'upper' (rad); a joint without them is 'continuous'".into())),
    };
    Ok(Hinge { axis, effort_nm: effort, velocity_rad_s: velocity, position_rad: position })
}

/// The body moved by the joint whose child link is `link`: that link and every link below
/// it on fixed joints, in `link`'s frame. A moving joint below it is a branch.
fn body_below(urdf: &Urdf, link: &str, next_on_path: Option<&str>) -> Result<Body, ChainError> {
    let inertial = |name: &str| urdf.links.iter().find(|l| l.name == name).and_then(|l| l.inertial.as_ref()).map(Body::from_inertial);
    let mut body = inertial(link).unwrap_or(Body::NONE);
    let mut stack = vec![(link.to_string(), Origin::default())];
    while let Some((l, placed)) = stack.pop() {
        for j in urdf.joints.iter().filter(|j| j.parent == l) {
            if j.kind != JointKind::Fixed {
                if Some(j.name.as_str()) == next_on_path {
                    continue;
                }
                return Err(joint_err(j, format!("is a moving joint off the chain to '{TOOL_LINK}' (a branch below link '{l}'): only a serial arm is supported")));
            }
            let o = compose(&placed, &j.origin);
            if let Some(b) = inertial(&j.child) {
                body = body.merged(&b.moved(&o));
            }
            stack.push((j.child.clone(), o));
        }
    }
    Ok(body)
}

/// Extracts the serial chain: the root link to `tool0` (or, without a `tool0` link, to the
/// end of the single chain of moving joints). Errors name the joint or link at fault.
pub fn chain(urdf: &Urdf) -> Result<Chain, ChainError> {
    chain_to(urdf, None)
}

/// [`chain`] to the link `tip` (`None`: `tool0` when the URDF has it).
pub fn chain_to(urdf: &Urdf, tip: Option<&str>) -> Result<Chain, ChainError> {
    let root = check_tree(urdf)?;
    let by_child: HashMap<&str, &UrdfJoint> = urdf.joints.iter().map(|j| (j.child.as_str(), j)).collect();
    if let Some(j) = urdf.joints.iter().find(|j| !matches!(j.kind, JointKind::Fixed | JointKind::Revolute | JointKind::Continuous)) {
        return Err(joint_err(j, format!("is {}: only revolute and continuous joints are supported", format!("{:?}", j.kind).to_lowercase())));
    }
    let moving = urdf.joints.iter().filter(|j| j.kind != JointKind::Fixed).count();
    let tip = if let Some(t) = tip {
        if !urdf.links.iter().any(|l| l.name == t) {
            return Err(ChainError::Link { link: t.to_string(), problem: "is the tool link asked for, but the URDF does not define it".into() });
        }
        t.to_string()
    } else if urdf.links.iter().any(|l| l.name == TOOL_LINK) {
        TOOL_LINK.to_string()
    } else {
        urdf.joints.iter().rev().find(|j| j.kind != JointKind::Fixed).map(|j| j.child.clone()).ok_or_else(|| ChainError::Tree("no moving joint".into()))?
    };
    let path = path_to(urdf, &by_child, &root, &tip)?;
    let on_path: Vec<&UrdfJoint> = path.iter().copied().filter(|j| j.kind != JointKind::Fixed).collect();
    if on_path.len() != NJ {
        let names: Vec<&str> = on_path.iter().map(|j| j.name.as_str()).collect();
        return Err(ChainError::Tree(format!("the chain from '{root}' to '{tip}' has {} moving joints ({}), the core models exactly {NJ}", on_path.len(), names.join(", "))));
    }
    if moving != NJ {
        let off = urdf.joints.iter().find(|j| j.kind != JointKind::Fixed && !on_path.iter().any(|p| p.name == j.name)).expect("a moving joint off the path");
        return Err(joint_err(off, format!("is a moving joint off the chain from '{root}' to '{tip}' (a branch): only a serial arm is supported")));
    }
    let mut joints = Vec::with_capacity(NJ);
    let mut placed = Origin::default();
    for (k, j) in path.iter().enumerate() {
        placed = compose(&placed, &j.origin);
        if j.kind == JointKind::Fixed {
            continue;
        }
        let h = hinge(j)?;
        let next = path[k + 1..].iter().find(|n| n.kind != JointKind::Fixed).map(|n| n.name.as_str());
        let b = body_below(urdf, &j.child, next)?;
        let inertia = core::array::from_fn(|r| core::array::from_fn(|c| b.i[(r, c)]));
        let data = JointData {
            name: "",
            origin_xyz: placed.xyz,
            origin_rpy: placed.rpy,
            axis: h.axis,
            effort_limit: h.effort_nm,
            velocity_limit: h.velocity_rad_s,
            position_limit: h.position_rad,
            mass: b.m,
            com: b.c.into(),
            inertia,
        };
        joints.push(ChainJoint { name: j.name.clone(), continuous: j.kind == JointKind::Continuous, data });
        placed = Origin::default();
    }
    let joints: [ChainJoint; NJ] = joints.try_into().expect("six moving joints, counted above");
    Ok(Chain { name: urdf.name.clone(), joints, tip, tool0: placed })
}
