//! The checked-in model data (controller/src/ur10_data.rs) equals what the URDF says, and
//! its numbers equal the chain Pinocchio reports for the same file.

use rbfst_tools::urdf;

fn root(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

#[test]
fn generated_file_is_up_to_date_with_the_urdf() {
    let text = std::fs::read_to_string(root("data/ur10.urdf")).unwrap();
    let chain = urdf::chain(&urdf::parse(&text).unwrap()).unwrap();
    let src = urdf::render(&chain, "data/ur10.urdf", &urdf::sha256_hex(text.as_bytes()));
    let checked_in = std::fs::read_to_string(root("controller/src/ur10_data.rs")).unwrap();
    assert!(src == checked_in, "controller/src/ur10_data.rs is stale: regenerate it with `rbfst gen-model`");
}

/// The kernels crate's unrolled chain (controller/kernels/src/chains/ur10_kinds.rs) is what
/// `rbfst gen-model --kinds` makes of the URDF, not written by hand.
#[test]
fn generated_kinds_are_up_to_date_with_the_urdf() {
    let text = std::fs::read_to_string(root("data/ur10.urdf")).unwrap();
    let chain = urdf::chain(&urdf::parse(&text).unwrap()).unwrap();
    let src = urdf::render_kinds(&chain, "data/ur10.urdf", &urdf::sha256_hex(text.as_bytes())).unwrap();
    let checked_in = std::fs::read_to_string(root("controller/kernels/src/chains/ur10_kinds.rs")).unwrap();
    assert!(src == checked_in, "controller/kernels/src/chains/ur10_kinds.rs is stale: regenerate it with `rbfst gen-model --kinds`");
    assert_eq!(rbfst_kernels::chains::ur10::AXES, [2, 1, 1, 1, 2, 1]);
}

#[test]
fn urdf_is_the_shared_model() {
    let text = std::fs::read_to_string(root("data/ur10.urdf")).unwrap();
    assert_eq!(urdf::sha256_hex(text.as_bytes()), "16e4d9c85f01d2533fa219d28e2e5a2ce93836be7afaf243b46be4ba76e0d4ea");
}

#[test]
fn generated_numbers_equal_pinocchios_chain() {
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root("data/ur10_pinocchio.json")).unwrap()).unwrap();
    let chain = r["meta"]["chain"].as_array().unwrap();
    let data = &rbfst_controller::ur10_data::UR10;
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    for (j, c) in data.joints.iter().zip(chain) {
        assert_eq!(j.name, c["name"].as_str().unwrap());
        let pl = &c["placement_in_parent_joint_frame"];
        for k in 0..3 {
            assert_eq!(j.origin_xyz[k], f(&pl["xyz"][k]));
            assert_eq!(j.origin_rpy[k], f(&pl["rpy"][k]));
            assert_eq!(j.axis[k], f(&c["axis_in_joint_frame"][k]));
            // Pinocchio's own body merging leaves an ulp here and there (0.2861499999999999).
            assert!((j.com[k] - f(&c["body"]["com"][k])).abs() < 1e-14, "{} com", j.name);
            for l in 0..3 {
                assert!((j.inertia[k][l] - f(&c["body"]["inertia_about_com"][k][l])).abs() < 1e-14, "{} inertia", j.name);
            }
        }
        assert_eq!(j.mass, f(&c["body"]["mass"]));
        assert_eq!(j.effort_limit, f(&c["effort_limit"]));
        assert_eq!(j.velocity_limit, f(&c["velocity_limit"]));
    }
    let t = &r["meta"]["tool0"]["placement_in_parent_joint_frame"];
    for k in 0..3 {
        assert_eq!(data.tool0_xyz[k], f(&t["xyz"][k]));
        assert_eq!(data.tool0_rpy[k].abs(), f(&t["rpy"][k]).abs());
    }
}

#[test]
fn malformed_urdf_gives_an_error_naming_the_field() {
    let bad = r#"<robot name="r"><link name="a"><inertial><mass value="abc"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#;
    let e = urdf::parse(bad).unwrap_err().to_string();
    assert!(e.contains("link 'a' <inertial> <mass>") && e.contains("abc"), "{e}");
}
