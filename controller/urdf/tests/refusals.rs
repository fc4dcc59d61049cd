//! What the loader refuses, each with a message naming the joint, link or field, and what it
//! accepts: side links, links without `<inertial>`, continuous joints, fixed joints between
//! moving ones.

use rbfst_urdf::{chain, parse, ChainError, ParseError, Robot};

/// A six-joint arm; `extra` is spliced in before `</robot>`, `edit` rewrites the text.
fn arm(extra: &str) -> String {
    let mut s = String::from(r#"<robot name="t"><link name="world"/><link name="l0"/>"#);
    s.push_str(r#"<joint name="base" type="fixed"><parent link="world"/><child link="l0"/><origin xyz="0 0 0.1" rpy="0 0 3.141592653589793"/></joint>"#);
    for k in 1..=6 {
        s.push_str(&format!(
            r#"<link name="l{k}"><inertial><mass value="{m}"/><origin xyz="0 0.01 0.05"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>"#,
            m = 2.0 / k as f64
        ));
        s.push_str(&format!(
            r#"<joint name="j{k}" type="revolute"><parent link="l{p}"/><child link="l{k}"/><origin xyz="0 0.1 0.2" rpy="0 {r} 0"/><axis xyz="0 0 1"/><limit effort="50" velocity="3" lower="-6.28" upper="6.28"/></joint>"#,
            p = k - 1,
            r = if k % 2 == 0 { "1.5707963267948966" } else { "0" }
        ));
    }
    s.push_str(r#"<link name="tool0"/><joint name="t0" type="fixed"><parent link="l6"/><child link="tool0"/><origin xyz="0 0 0.09"/></joint>"#);
    s.push_str(extra);
    s.push_str("</robot>");
    s
}

fn refused(text: &str) -> String {
    match Robot::from_urdf_str(text, "test.urdf") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_test_arm_loads() {
    let r = Robot::from_urdf_str(&arm(""), "test.urdf").unwrap();
    assert_eq!(r.name, "t");
    assert_eq!(r.limits.torque_nm, [50.0; 6]);
    // The fixed base joint is composed into joint 1's placement: Rz(pi) (0, 0.1, 0.2) + (0, 0, 0.1).
    let o = r.chain.joints[0].origin();
    assert!((o.xyz[0] - 0.0).abs() < 1e-15 && (o.xyz[1] + 0.1).abs() < 1e-15 && (o.xyz[2] - 0.3).abs() < 1e-15, "{o:?}");
}

#[test]
fn non_revolute_joints_are_refused_by_name() {
    for kind in ["prismatic", "floating", "planar"] {
        let e = refused(&arm("").replace(r#"name="j3" type="revolute""#, &format!(r#"name="j3" type="{kind}""#)));
        assert!(e.contains("test.urdf") && e.contains("joint 'j3'") && e.contains(kind), "{e}");
    }
    let e = refused(&arm("").replace(r#"name="j3" type="revolute""#, r#"name="j3" type="screw""#));
    assert!(e.contains("joint 'j3'") && e.contains("screw"), "{e}");
}

#[test]
fn a_branch_of_moving_joints_is_refused_by_name() {
    let finger = r#"<link name="f"/><joint name="finger" type="revolute"><parent link="l4"/><child link="f"/><axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="0" upper="1"/></joint>"#;
    let e = refused(&arm(finger));
    assert!(e.contains("joint 'finger'") && e.contains("branch"), "{e}");
    // The same finger under a fixed side link of l4.
    let side = r#"<link name="s"/><joint name="side" type="fixed"><parent link="l4"/><child link="s"/></joint><link name="f"/><joint name="finger" type="continuous"><parent link="s"/><child link="f"/><limit effort="1" velocity="1"/></joint>"#;
    let e = refused(&arm(side));
    assert!(e.contains("joint 'finger'") && e.contains("branch"), "{e}");
}

#[test]
fn not_six_moving_joints_are_refused() {
    let five = arm("").replace(r#"name="j6" type="revolute""#, r#"name="j6" type="fixed""#);
    let e = refused(&five);
    assert!(e.contains("5 moving joints") && e.contains("exactly 6"), "{e}");
    let seven = arm(r#"<link name="l7"/><joint name="j7" type="continuous"><parent link="tool0"/><child link="l7"/><limit effort="1" velocity="1"/></joint>"#);
    let e = refused(&seven);
    assert!(e.contains("j7") && e.contains("branch"), "{e}");
}

#[test]
fn bodies_that_are_not_rigid_are_refused_by_link() {
    let e = refused(&arm("").replacen(r#"<mass value="0.5"/>"#, r#"<mass value="-0.5"/>"#, 1));
    assert!(e.contains("link 'l4'") && e.contains("negative"), "{e}");
    let e = refused(&arm("").replacen(r#"ixx="0.02""#, r#"ixx="-0.02""#, 1));
    assert!(e.contains("link 'l1'") && e.contains("positive semi-definite"), "{e}");
    let e = refused(&arm("").replacen(r#"izz="0.01""#, r#"izz="0.05""#, 1));
    assert!(e.contains("link 'l1'") && e.contains("triangle inequality"), "{e}");
    // A thin rod (I3 = 0, I1 = I2) is fine.
    assert!(Robot::from_urdf_str(&arm("").replacen(r#"izz="0.01""#, r#"izz="0""#, 1), "t").is_ok());
}

#[test]
fn missing_or_non_finite_numbers_are_refused_by_field() {
    let e = refused(&arm("").replacen(r#"<mass value="2"/>"#, "<mass/>", 1));
    assert!(e.contains("link 'l1' <inertial> <mass>") && e.contains("missing attribute 'value'"), "{e}");
    for bad in ["nan", "inf", "1e999", "abc"] {
        let e = refused(&arm("").replacen(r#"xyz="0 0.1 0.2""#, &format!(r#"xyz="0 {bad} 0.2""#), 1));
        assert!(e.contains("joint 'j1' <origin>") && e.contains(bad) && e.contains("finite"), "{e}");
    }
    let e = refused(&arm("").replacen(r#"iyz="0""#, r#"iyz="NaN""#, 1));
    assert!(e.contains("link 'l1' <inertial> <inertia>") && e.contains("iyz"), "{e}");
    let e = refused(&arm("").replacen(r#"xyz="0 0.1 0.2""#, r#"xyz="0 0.1""#, 1));
    assert!(e.contains("expected 3 numbers"), "{e}");
    let e = refused(&arm("").replacen(r#" lower="-6.28""#, "", 1));
    assert!(e.contains("joint 'j1'") && e.contains("lower") && e.contains("continuous"), "{e}");
    let e = refused(&arm("").replacen(r#"effort="50""#, r#"effort="0""#, 1));
    assert!(e.contains("joint 'j1'") && e.contains("effort is 0"), "{e}");
    let e = refused(&arm("").replacen(r#"<limit effort="50" velocity="3" lower="-6.28" upper="6.28"/>"#, "", 1));
    assert!(e.contains("joint 'j1'") && e.contains("no <limit>"), "{e}");
    let e = refused(&arm("").replacen(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 0"/>"#, 1));
    assert!(e.contains("joint 'j1'") && e.contains("axis"), "{e}");
    assert!(matches!(parse("<robot><link"), Err(ParseError::Xml(_))));
    assert!(matches!(parse("<model/>"), Err(ParseError::NotARobot(_))));
}

#[test]
fn broken_trees_are_refused() {
    let e = refused(&arm(r#"<link name="l3"/>"#));
    assert!(e.contains("link 'l3'") && e.contains("twice"), "{e}");
    let e = refused(&arm(r#"<joint name="x" type="fixed"><parent link="l2"/><child link="nowhere"/></joint>"#));
    assert!(e.contains("joint 'x'") && e.contains("nowhere"), "{e}");
    let e = refused(&arm(r#"<link name="island"/>"#));
    assert!(e.contains("2 root links") && e.contains("island"), "{e}");
    let e = refused(&arm(r#"<joint name="x" type="fixed"><parent link="l5"/><child link="l2"/></joint>"#));
    assert!(e.contains("link 'l2'") && e.contains("more than one joint"), "{e}");
}

#[test]
fn side_links_massless_frames_continuous_joints_and_fixed_joints_between_are_accepted() {
    // A side link with mass on l6, a massless frame, a continuous wrist, a fixed joint between j3 and j4.
    let extra = r#"<link name="ft"><inertial><mass value="0.3"/><origin xyz="0.05 0 0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link><joint name="ft_joint" type="fixed"><parent link="l6"/><child link="ft"/><origin rpy="3.141592653589793 0 0"/></joint><link name="frame"/><joint name="frame_joint" type="fixed"><parent link="l2"/><child link="frame"/></joint>"#;
    let text = arm(extra)
        .replace(r#"name="j6" type="revolute""#, r#"name="j6" type="continuous""#)
        .replace(r#"<joint name="j4" type="revolute"><parent link="l3"/>"#, r#"<link name="mid"/><joint name="mid_joint" type="fixed"><parent link="l3"/><child link="mid"/><origin xyz="0.01 0 0" rpy="0.2 0 0"/></joint><joint name="j4" type="revolute"><parent link="mid"/>"#);
    let r = Robot::from_urdf_str(&text, "t").unwrap();
    assert_eq!(r.limits.position_rad[5], [f64::NEG_INFINITY, f64::INFINITY]);
    assert!((r.chain.joints[5].data.mass - (2.0 / 6.0 + 0.3)).abs() < 1e-15);
    assert_eq!(r.chain.joints[1].data.mass, 1.0);
    // j4's placement: the fixed joint's (0.01 0 0, roll 0.2) composed with j4's own (0 0.1 0.2, pitch pi/2).
    let o = r.chain.joints[3].origin();
    let (c, s) = (0.2f64.cos(), 0.2f64.sin());
    assert!((o.xyz[0] - 0.01).abs() < 1e-15 && (o.xyz[1] - (0.1 * c - 0.2 * s)).abs() < 1e-15 && (o.xyz[2] - (0.1 * s + 0.2 * c)).abs() < 1e-15, "{o:?}");
    let want = nalgebra::Rotation3::from_euler_angles(0.2, 0.0, 0.0) * nalgebra::Rotation3::from_euler_angles(0.0, core::f64::consts::FRAC_PI_2, 0.0);
    let got = nalgebra::Rotation3::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]);
    assert!((want.matrix() - got.matrix()).amax() < 1e-15, "{o:?}");
    // Without a tool0 link the chain ends at the last moving joint's child.
    let no_tool = arm("").replace(r#"<link name="tool0"/><joint name="t0" type="fixed"><parent link="l6"/><child link="tool0"/><origin xyz="0 0 0.09"/></joint>"#, "");
    let c = chain(&parse(&no_tool).unwrap()).unwrap();
    assert_eq!((c.tip.as_str(), c.tool0), ("l6", Default::default()));
    assert!(matches!(chain(&parse(r#"<robot name="x"><link name="a"/></robot>"#).unwrap()), Err(ChainError::Tree(_))));
}
