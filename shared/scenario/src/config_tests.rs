//! Tests of the configuration: every key's bad values through the file and the command line.
use super::*;

fn err(text: &str) -> ConfigError {
    RunConfig::from_toml("t.toml", text).unwrap_err()
}

#[test]
fn empty_file_is_the_default() {
    assert_eq!(RunConfig::from_toml("t.toml", "").unwrap(), RunConfig::default());
}

#[test]
fn the_checked_in_default_is_the_compiled_default() {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/default.toml");
    let c = RunConfig::load(Path::new(p)).unwrap();
    // The file names the default arm; the compiled default names none (the same arm).
    assert_eq!(c.robot_args.robot.as_deref(), Some("ur10"));
    let c = RunConfig { robot_args: RobotArgs::default(), ..c };
    assert_eq!(c, RunConfig::default(), "config/default.toml drifted from RunConfig::default()");
}

#[test]
fn negative_gain_names_key_and_value() {
    let e = err("[controller]\nlambda = [30.0, -1.0, 30.0, 25.0, 25.0, 40.0]\n");
    assert_eq!(e.key(), Some("controller.lambda[1]"));
    assert_eq!(e.to_string(), "t.toml: controller.lambda[1] = -1: must be positive and finite");
}

#[test]
fn nan_gain_names_key_and_value() {
    let e = err("[controller]\ngamma = nan\n");
    assert_eq!(e.to_string(), "t.toml: controller.gamma = NaN: must be positive and finite");
    let e = err("[controller]\nalpha = [10.0, 10.0, nan, 25.0, 25.0, 80.0]\n");
    assert_eq!(e.key(), Some("controller.alpha[2]"));
    assert!(e.to_string().contains("= NaN"));
}

#[test]
fn wrong_array_length_names_key_and_value() {
    let e = err("[controller]\nbeta = [20.0, 20.0, 20.0]\n");
    assert_eq!(e.to_string(), "t.toml: controller.beta = [20, 20, 20]: expected 6 values, got 3");
    let e = err("[plant.friction]\ncoefficients = [[1.0, 2.0]]\n");
    assert_eq!(e.key(), Some("plant.friction.coefficients"));
}

#[test]
fn unknown_key_is_named() {
    let msg = err("[controller]\nlamda = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n").to_string();
    assert!(msg.contains("unknown field `lamda`"), "{msg}");
    let msg = err("speed = 3\n").to_string();
    assert!(msg.contains("unknown field `speed`"), "{msg}");
}

#[test]
fn zero_period_is_refused() {
    let e = err("[loop]\nperiod_ns = 0\n");
    assert_eq!(e.to_string(), "t.toml: loop.period_ns = 0: the period must be positive (accepted: 10000 to 1000000000 ns)");
}

#[test]
fn other_n_is_refused_with_reason() {
    let e = err("[controller]\nrbf_nodes = 64\n");
    let m = e.to_string();
    assert!(m.starts_with("t.toml: controller.rbf_nodes = 64: this build supports N = 120 only"), "{m}");
}

#[test]
fn cross_checks() {
    let e = err("[controller]\ntorque_limits_nm = [330.0, 330.0, 150.0, 60.0, 56.0, 56.0]\n");
    assert_eq!(e.key(), Some("controller.torque_limits_nm[3]"));
    let e = err("[loop]\nperiod_ns = 50000000\n");
    assert!(e.to_string().contains("exceeds controller.dt_max_s"), "{e}");
    let e = err("prefix = \"a b\"\n");
    assert_eq!(e.key(), Some("prefix"));
    let e = err("[scenario]\ncontroller = \"pid\"\n");
    assert_eq!(e.key(), Some("scenario.controller"));
    let e = err("[loop]\nmiss_limit = 0\n");
    assert_eq!(e.key(), Some("loop.miss_limit"));
    let e = err("[plant.perturbation]\nmass_scale = [1.0, 1.2, -1.2, 1.0, 1.0, 1.0]\n");
    assert_eq!(e.key(), Some("plant.perturbation.mass_scale[2]"));
    let e = err("[loop]\nperiod_ns = \"fast\"\n");
    assert!(e.to_string().contains("period_ns"), "{e}");
}

#[test]
fn the_arm_gives_the_model_and_the_limits() {
    let c = RunConfig::from_toml("t.toml", "robot = \"ur5e\"\n").unwrap();
    let ur5e = Robot::from_name("ur5e").unwrap();
    assert_eq!(c.robot, ur5e);
    assert_eq!(c.controller.gains.torque_limits_nm, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
    assert_eq!(c.plant.torque_limits_nm, c.controller.gains.torque_limits_nm);
    assert_eq!(c.plant.speed_limits_rad_s, [core::f64::consts::PI; 6]);
    assert_eq!(c.plant.arm, ur5e.chain.model_data());
    // The UR10 default: SPEC §1's limits and the core's compiled model, to the bit.
    let d = RunConfig::default();
    assert_eq!(d.plant.torque_limits_nm, rbfst_controller::TORQUE_LIMITS_NM);
    assert_eq!(rbfst_controller::Model::<f64>::from_data(&d.plant.arm, d.plant.armature_kgm2), rbfst_controller::Model::ur10());
    assert_eq!(d.robot.model().frames(), rbfst_controller::Model::<f64>::ur10().frames());
    // A limit the arm does not have is refused against the arm's.
    let e = err("robot = \"ur5e\"\n[controller]\ntorque_limits_nm = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]\n");
    assert_eq!(e.key(), Some("controller.torque_limits_nm[0]"), "{e}");
    assert_eq!(err("robot = \"ur11\"\n").to_string(), "t.toml: robot = \"ur11\": accepted one of ur10, ur3e, ur5e, ur10e, ur16e, ur20, ur30");
    assert_eq!(err("robot = \"ur5e\"\nurdf = \"a.urdf\"\n").key(), Some("urdf"));
    // The command line's --urdf replaces the file's robot (and --robot the file's urdf).
    let mut o = Overrides::new();
    o.opt("robot", "--robot", Some("ur3e".to_string()));
    let dir = std::env::temp_dir().join(format!("rbfst-cfg-arm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("c.toml");
    std::fs::write(&p, "urdf = \"/nonexistent.urdf\"\n").unwrap();
    assert_eq!(RunConfig::resolve(Some(&p), &o).unwrap().robot.name, "ur3e");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn values_are_taken() {
    let c = RunConfig::from_toml("t.toml", "prefix = \"p1\"\n[loop]\nperiod_ns = 2000000\n[controller]\nw_max = 50.0\n[plant]\ndisturbance_amplitude_nm = 2.0\n").unwrap();
    assert_eq!(c.prefix.as_deref(), Some("p1"));
    assert_eq!(c.timing.period_ns, 2_000_000);
    assert_eq!(c.controller.gains.w_max, 50.0);
    assert_eq!(c.plant.disturbance_amplitude_nm, 2.0);
}

/// Every key of the file with its bad values, each refused the same way from the file and
/// from a command-line flag: the message names the key (file) or the flag and key (command
/// line), the value, and the range.
#[test]
fn every_field_is_checked_once_for_file_and_command_line() {
    use toml::Value as V;
    let f = |x: f64| V::Float(x);
    let i = |x: i64| V::Integer(x);
    let six = |x: f64| V::Array(vec![V::Float(x); 6]);
    let rows = |c: usize, x: f64| V::Array(vec![V::Array(vec![V::Float(x); c]); 6]);
    let seconds = [f(-1.0), f(0.0), f(f64::NAN), f(f64::INFINITY), f(1e300)];
    let table: Vec<(&str, Vec<V>)> = vec![
        ("prefix", vec![V::String("a b".into()), V::String(String::new()), V::String("/x".into())]),
        ("robot", vec![V::String("ur11".into()), V::String(String::new())]),
        ("urdf", vec![V::String("/nonexistent.urdf".into())]),
        ("calibration", vec![V::String("/nonexistent.yaml".into())]),
        ("scenario.controller", vec![V::String("pid".into())]),
        ("scenario.trajectory", vec![V::String("/nonexistent.csv".into()), V::String("circle".into())]),
        ("scenario.duration_s", seconds.to_vec()),
        ("loop.period_ns", vec![i(0), i(-5), i(1), i(9_999), i(50_000_000), i(i64::MAX)]),
        ("loop.miss_limit", vec![i(0), i(-1), i(10_000_000)]),
        ("loop.handshake_timeout_s", seconds.to_vec()),
        ("loop.wait", vec![V::String("spin".into()), V::String("wake-ahead:0".into()), V::String("wake-ahead:x".into()), V::String("wake-ahead:501".into()), V::String(String::new())]),
        ("controller.lambda", vec![six(-1.0), six(f64::NAN), V::Array(vec![f(1.0); 2])]),
        ("controller.alpha", vec![six(0.0), six(f64::INFINITY)]),
        ("controller.beta", vec![six(-2.0)]),
        ("controller.smc_gain", vec![six(f64::NAN)]),
        ("controller.gamma", vec![f(-0.5), f(f64::NAN)]),
        ("controller.w_max", vec![f(0.0), f(f64::INFINITY)]),
        ("controller.v_clamp", vec![f(-1.0)]),
        ("controller.dt_max_s", vec![f(0.0), f(f64::NAN)]),
        ("controller.torque_limits_nm", vec![six(-1.0), six(1e9)]),
        ("controller.q_max_rad", vec![six(0.0)]),
        ("controller.qd_max_rad_s", vec![six(f64::NAN)]),
        ("controller.rbf_nodes", vec![i(64), i(0)]),
        ("controller.rejoin_s", seconds.to_vec()),
        ("controller.rejoin_above_s", vec![f(0.0), f(f64::NAN)]),
        ("controller.rejoin_acc_rad_s2", vec![f(-1.0)]),
        ("plant.disturbance_amplitude_nm", vec![f(-1.0), f(f64::NAN)]),
        ("plant.disturbance_frequency_hz", vec![f(-1.0), f(f64::INFINITY)]),
        ("plant.torque_limits_nm", vec![six(0.0), six(100.0)]),
        ("plant.integrator", vec![V::String("euler".into())]),
        ("plant.substeps", vec![i(0), i(1_000_000)]),
        ("plant.safe_damping_nms", vec![six(-1.0)]),
        ("plant.brake_delay_s", vec![f(-1.0), f(f64::NAN), f(1e300)]),
        ("plant.armature_kgm2", vec![six(-0.1)]),
        ("plant.perturbation.mass_scale", vec![six(0.0)]),
        ("plant.perturbation.com_shift_m", vec![rows(3, f64::NAN), rows(2, 0.0)]),
        ("plant.perturbation.inertia_scale", vec![six(-1.0)]),
        ("plant.friction.coefficients", vec![rows(5, f64::INFINITY), rows(4, 0.0)]),
        ("rt.plant_cpu", vec![i(-1), i(99_999)]),
        ("rt.controller_cpu", vec![i(4096)]),
        ("rt.plant_priority", vec![i(0), i(100)]),
        ("rt.controller_priority", vec![i(-3)]),
        ("telemetry.record", vec![V::String(String::new())]),
        ("telemetry.foxglove", vec![V::String("localhost:8765".into()), V::String("127.0.0.1".into()), V::String(":99999".into())]),
        ("telemetry.foxglove_rate_hz", vec![f(0.0), f(-1.0), f(f64::NAN), f(10_001.0)]),
    ];
    let mut tried = 0;
    for (key, bads) in &table {
        for bad in bads {
            let mut t = toml::Table::new();
            set_dotted(&mut t, key, bad.clone());
            // NaN and inf have TOML spellings; toml writes them.
            let text = toml::to_string(&t).unwrap();
            let from_file = RunConfig::from_toml("t.toml", &text).expect_err(&format!("file: {key} = {bad}"));
            let mut o = Overrides::new();
            o.opt(key, "--the-flag", Some(bad.clone()));
            let from_flag = RunConfig::resolve(None, &o).expect_err(&format!("flag: {key} = {bad}"));
            let (ef, eo) = (from_file.to_string(), from_flag.to_string());
            let leaf = key.rsplit('.').next().unwrap();
            assert!(ef.starts_with("t.toml: ") && ef.contains(leaf), "file {key} = {bad}: {ef}");
            assert!(eo.starts_with("command line: "), "flag {key} = {bad}: {eo}");
            if let (Some(kf), Some(ko)) = (from_file.key(), from_flag.key()) {
                if !kf.starts_with(key) {
                    // A cross-check refuses the other key and names this one in its reason.
                    assert!(ef.contains(key) && eo.contains(key), "{key} = {bad}: {ef} / {eo}");
                    continue;
                }
                assert_eq!(ko, format!("--the-flag ({kf})"), "flag {key}: {eo}");
                // The same refusal, the same reason, from both paths.
                assert_eq!(ef.split_once(": ").unwrap().1.split_once(" = ").unwrap().1, eo.split_once(" = ").unwrap().1, "{key}");
            }
            tried += 1;
        }
    }
    assert!(tried >= 70, "{tried} bad values tried");
}

#[test]
fn wait_modes_parse_and_busy_poll_is_wait_busy() {
    let wait = |text: &str| RunConfig::from_toml("t.toml", text).map(|c| (c.timing.wait, c.timing.busy_poll));
    assert_eq!(wait("").unwrap(), (WaitChoice::Event, false));
    assert_eq!(wait("[loop]\nbusy_poll = true").unwrap(), (WaitChoice::Busy, true));
    assert_eq!(wait("[loop]\nwait = \"busy\"").unwrap(), (WaitChoice::Busy, true));
    assert_eq!(wait("[loop]\nwait = \"wake-ahead\"").unwrap(), (WaitChoice::WakeAhead { lead_us: None }, false));
    assert_eq!(wait("[loop]\nwait = \"wake-ahead:40\"").unwrap(), (WaitChoice::WakeAhead { lead_us: Some(40) }, false));
    // LEAD at most half the period: 500 µs at 1 kHz, 50 µs at 10 kHz.
    assert_eq!(wait("[loop]\nwait = \"wake-ahead:500\"").unwrap().0, WaitChoice::WakeAhead { lead_us: Some(500) });
    let e = wait("[loop]\nperiod_ns = 100000\nwait = \"wake-ahead:60\"").unwrap_err().to_string();
    assert!(e.contains("loop.wait") && e.contains("wake-ahead:60") && e.contains("between 1 and 50"), "{e}");
    // --busy-poll and another wait disagree: refused, naming both.
    let mut o = Overrides::new();
    o.flag("loop.busy_poll", "--busy-poll", true).opt("loop.wait", "--wait", Some("wake-ahead".to_string()));
    let e = RunConfig::resolve(None, &o).unwrap_err().to_string();
    assert!(e.contains("--wait (loop.wait)") && e.contains("busy_poll"), "{e}");
    for w in ["event", "busy", "wake-ahead", "wake-ahead:25"] {
        assert_eq!(WaitChoice::parse(w).unwrap().spec(), w, "spec round trip");
    }
    // Whether a wait was chosen at all (`rbfst run` has a default of its own).
    let given = |text: &str| RunConfig::from_toml("t.toml", text).unwrap().timing.wait_given;
    assert!(!given("") && !given("[loop]\nlockstep = true") && !given("[loop]\nbusy_poll = false"));
    assert!(given("[loop]\nwait = \"event\"") && given("[loop]\nbusy_poll = true"));
}

#[test]
fn large_and_tiny_values_are_written_as_a_person_would() {
    let mut o = Overrides::new();
    o.opt("loop.handshake_timeout_s", "--handshake-timeout", Some(1e300));
    let e = RunConfig::resolve(None, &o).unwrap_err().to_string();
    assert_eq!(e, "command line: --handshake-timeout (loop.handshake_timeout_s) = 1e300: must be a number of seconds in (0, 3600]");
    let mut o = Overrides::new();
    o.opt("scenario.duration_s", "--duration", Some(86_400.0)).opt_u64("loop.period_ns", "--period-ns", Some(10_000));
    let e = RunConfig::resolve(None, &o).unwrap_err().to_string();
    assert!(e.contains("--duration (scenario.duration_s) = 86400") && e.contains("8.640e9 ticks"), "{e}");
}

#[test]
fn flags_override_the_file_and_a_switch_leaves_it_alone() {
    let dir = std::env::temp_dir().join(format!("rbfst-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("c.toml");
    std::fs::write(&p, "[loop]\nlockstep = true\nmiss_limit = 7\n").unwrap();
    let mut o = Overrides::new();
    o.opt_u64("loop.miss_limit", "--miss-limit", Some(3)).flag("loop.lockstep", "--lockstep", false);
    let c = RunConfig::resolve(Some(&p), &o).unwrap();
    assert_eq!(c.timing.miss_limit, 3);
    assert!(c.timing.lockstep, "an absent switch keeps the file's true");
    let e = RunConfig::resolve(Some(&dir.join("missing.toml")), &o).unwrap_err().to_string();
    assert!(e.contains("missing.toml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_telemetry_section_is_read() {
    let c = RunConfig::from_toml("t.toml", "[telemetry]\nrecord = \"a.mcap\"\nfoxglove = \"127.0.0.1:0\"\nfoxglove_rate_hz = 50.0\n").unwrap();
    assert_eq!(c.telemetry.record.as_deref(), Some(Path::new("a.mcap")));
    assert_eq!(c.telemetry.foxglove, Some("127.0.0.1:0".parse().unwrap()));
    assert_eq!(c.telemetry.foxglove_rate_hz, Some(50.0));
    let e = err("[telemetry]\nfoxglove_rate_hz = 0.0\n");
    assert_eq!(e.to_string(), "t.toml: telemetry.foxglove_rate_hz = 0: must be a rate in (0, 10000] Hz");
    assert_eq!(RunConfig::default().telemetry, TelemetryConfig::default());
}
