//! `rbfst study` (issue 20): the properties its numbers rest on, not the numbers. Determinism
//! and a parallel run equal to the serial one, shards merged equal to one run (byte for byte,
//! through the CLI), `rbfst sim --plant-draw` equal to the study's result for that draw, the
//! sampled parameters within their stated ranges, the default draw equal to `rbfst sim`, and
//! the runs in lanes equal to the runs one by one.
//! Short runs (2 s) and few draws keep it to seconds.

use proptest::prelude::*;
use rbfst_controller::{ControllerKind, NJ};
use rbfst_plant::Plant;
use rbfst_scenario::draw::{self, Draw};
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_tools::reproduce::TABLE_ORDER;
use rbfst_tools::sim::{simulate, SimConfig};
use rbfst_tools::study::monte_carlo::{self, MonteCarlo, Shard};
use rbfst_tools::study::Setup;
use rbfst_urdf::Robot;
use std::path::{Path, PathBuf};
use std::process::Command;

const DURATION_S: f64 = 2.0;

fn setup() -> Setup {
    Setup::new(&Robot::default_arm(), Some(DURATION_S)).expect("the default scenario")
}

fn rbfst() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rbfst"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rbfst-study-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn run_ok(c: &mut Command) -> String {
    let out = c.output().expect("rbfst runs");
    assert!(out.status.success(), "{:?} failed: {}", c, String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn run_err(args: &[&str]) -> String {
    let out = rbfst().args(args).output().expect("rbfst runs");
    assert_eq!(out.status.code(), Some(2), "{args:?} should fail with exit 2: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_parallel_run_equals_the_serial_run_and_repeats_itself() {
    let s = setup();
    let serial = monte_carlo::run(&s, 11, 3, None, 1).expect("serial");
    let parallel = monte_carlo::run(&s, 11, 3, None, 2).expect("parallel");
    assert_eq!(serde_json::to_string(&serial).expect("json"), serde_json::to_string(&parallel).expect("json"));
    assert_eq!(serial, monte_carlo::run(&s, 11, 3, None, 2).expect("again"));
    // Draw k does not depend on N: the first draws of a larger study are the same plants.
    let more = monte_carlo::run(&s, 11, 4, None, 2).expect("four draws");
    assert_eq!(&more.results[..3], &serial.results[..]);
    // And another seed gives other plants.
    assert_ne!(Draw::sample(11, 0), Draw::sample(12, 0));
    assert_eq!(serial.summary.claims.iter().map(|c| c.id.as_str()).collect::<Vec<_>>(), ["1a", "1b", "2", "3a", "3b", "4a"]);
    assert!(serial.summary.claims.iter().all(|c| c.of == 3 && c.passed <= 3));
}

#[test]
fn shards_partition_the_draws() {
    for draws in [0u64, 1, 5, 7, 200] {
        for count in 1..=9u64 {
            let ranges: Vec<_> = (0..count).map(|index| Shard { index, count }.range(draws)).collect();
            assert_eq!(ranges[0].start, 0);
            assert_eq!(ranges[count as usize - 1].end, draws);
            assert!(ranges.windows(2).all(|w| w[0].end == w[1].start), "{draws} draws in {count} shards: {ranges:?}");
        }
    }
    assert!(Shard::parse("2/2").is_err() && Shard::parse("0/0").is_err() && Shard::parse("x").is_err());
    assert_eq!(Shard::parse("1/4").expect("valid"), Shard { index: 1, count: 4 });
}

#[test]
fn merged_shards_equal_one_run_byte_for_byte() {
    let dir = tmp("merge");
    let common = ["--seed", "5", "--draws", "3", "--duration", "2", "--jobs", "2"];
    let one = dir.join("one.json");
    run_ok(rbfst().args(["study", "monte-carlo"]).args(common).arg("--json").arg(&one));
    let mut parts = Vec::new();
    // Given out of order, and one shard empty (4 shards of 3 draws).
    for i in [2, 0, 3, 1] {
        let p = dir.join(format!("part{i}.json"));
        run_ok(rbfst().args(["study", "monte-carlo"]).args(common).args(["--shard", &format!("{i}/4")]).arg("--json").arg(&p));
        parts.push(p);
    }
    let merged = dir.join("merged.json");
    run_ok(rbfst().args(["study", "merge"]).args(&parts).arg("--json").arg(&merged));
    let (a, b) = (std::fs::read(&one).expect("one"), std::fs::read(&merged).expect("merged"));
    assert!(a == b, "merge of the shards differs from the one run");
    // A shard missing, or given twice, is refused, naming the draw.
    let e = run_err(&["study", "merge", parts[0].to_str().expect("utf-8"), parts[1].to_str().expect("utf-8"), "--json", merged.to_str().expect("utf-8")]);
    assert!(e.contains("missing"), "{e}");
    let p = parts[3].to_str().expect("utf-8");
    let e = run_err(&["study", "merge", p, p, parts[0].to_str().expect("utf-8"), parts[1].to_str().expect("utf-8"), "--json", merged.to_str().expect("utf-8")]);
    assert!(e.contains("two files"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn read_study(p: &Path) -> MonteCarlo {
    serde_json::from_str(&std::fs::read_to_string(p).expect("study json")).expect("a study file")
}

#[test]
fn sim_plant_draw_replays_the_studys_result_for_that_draw() {
    let dir = tmp("replay");
    let study = dir.join("study.json");
    run_ok(rbfst().args(["study", "monte-carlo", "--seed", "9", "--draws", "3", "--duration", "2", "--json"]).arg(&study));
    let mc = read_study(&study);
    for (k, kind) in [(2u64, ControllerKind::RbfStsmc), (1, ControllerKind::Smc), (0, ControllerKind::Stsmc)] {
        let out = dir.join(format!("sim_{k}.json"));
        run_ok(rbfst().args(["sim", "--controller", kind.name(), "--duration", "2", "--plant-draw", &format!("9:{k}"), "--json"]).arg(&out));
        let sim: TrackingReport = serde_json::from_str(&std::fs::read_to_string(&out).expect("sim json")).expect("report");
        let c = mc.controllers.iter().position(|n| n == kind.name()).expect("controller in the study");
        assert_eq!(sim, mc.results[k as usize].runs[c], "draw {k}, {}", kind.name());
        assert_eq!(mc.results[k as usize].draw, Draw::sample(9, k));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_default_draw_equals_rbfst_sim() {
    let s = setup();
    let plant = Draw::nominal(s.plant()).plant_config(s.plant());
    // The same true model to the bit (the perturbation written into the arm).
    let q0 = DesiredTrajectory::from_name("quintic").expect("quintic").start();
    assert_eq!(Plant::new(plant.clone(), q0).model(), Plant::new(s.plant().clone(), q0).model());
    for kind in TABLE_ORDER {
        let mut cfg = SimConfig::paper(kind, DesiredTrajectory::from_name("quintic").expect("quintic"));
        cfg.duration_s = Some(DURATION_S);
        let sim = simulate(&cfg, false).expect("sim");
        let study = s.run(kind, &s.base.gains, &plant).expect("study run");
        assert_eq!(study.report, sim.report, "{}", kind.name());
    }
}

/// The study's runs four at a time in lanes (their plants in one lane ABA) equal the same runs
/// one by one, to the bit: the four controllers and a fifth run with other gains (which goes
/// alone), on draws with and without a payload.
#[test]
fn runs_in_lanes_equal_the_runs_one_by_one() {
    let s = setup();
    let mut runs: Vec<_> = TABLE_ORDER.iter().map(|&kind| (kind, s.base.gains.clone())).collect();
    let mut low = s.base.gains.clone();
    low.alpha = low.alpha.map(|a| a * 0.1);
    low.gamma = 50.0;
    runs.insert(1, (ControllerKind::RbfStsmc, low));
    for k in 0..4 {
        let plant = Draw::sample(5, k).plant_config(s.plant());
        let grouped = s.run_group(&runs, &plant);
        assert_eq!(grouped.len(), runs.len());
        for ((kind, gains), r) in runs.iter().zip(grouped) {
            let (r, one) = (r.expect("grouped run"), s.run(*kind, gains, &plant).expect("one run"));
            assert_eq!((r.report, r.plant_failures), (one.report, one.plant_failures), "draw {k}, {}", kind.name());
        }
    }
}

#[test]
fn a_payload_is_merged_into_the_last_link_after_the_perturbation() {
    let s = setup();
    let mut d = Draw::nominal(s.plant());
    d.payload_kg = 3.0;
    let with = d.plant_config(s.plant());
    d.payload_kg = 0.0;
    let without = d.plant_config(s.plant());
    let (a, b) = (&with.arm.joints[NJ - 1], &without.arm.joints[NJ - 1]);
    assert!((a.mass - (b.mass + 3.0)).abs() < 1e-12);
    // The centre of mass moves towards tool0 by the payload's share of the lever.
    let tool = s.plant().arm.tool0_xyz;
    for i in 0..3 {
        let expect = (b.com[i] * b.mass + tool[i] * 3.0) / (b.mass + 3.0);
        assert!((a.com[i] - expect).abs() < 1e-12, "com[{i}] {} vs {expect}", a.com[i]);
    }
    assert_eq!(&with.arm.joints[..NJ - 1], &without.arm.joints[..NJ - 1]);
}

#[test]
fn bad_flags_are_refused_naming_the_flag_and_range() {
    let e = run_err(&["study", "monte-carlo", "--draws", "0"]);
    assert!(e.contains("--draws 0") && e.contains("1..="), "{e}");
    let e = run_err(&["study", "monte-carlo", "--draws", "2", "--shard", "3/2"]);
    assert!(e.contains("--shard 3/2") && e.contains("0 <= I < N"), "{e}");
    let e = run_err(&["study", "gains", "--jobs", "0"]);
    assert!(e.contains("--jobs 0"), "{e}");
    let e = run_err(&["study", "monte-carlo", "--draws", "2", "--duration", "-1"]);
    assert!(e.contains("--duration"), "{e}");
    let e = run_err(&["study", "monte-carlo", "--draws", "2", "--json", "/nonexistent-dir/x.json"]);
    assert!(e.contains("--json"), "{e}");
    let e = run_err(&["sim", "--plant-draw", "7-3"]);
    assert!(e.contains("--plant-draw 7-3") && e.contains("SEED:INDEX"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn sampled_parameters_stay_within_their_ranges(seed in any::<u64>(), index in any::<u64>()) {
        let d = Draw::sample(seed, index);
        prop_assert_eq!(d.check_ranges(), Ok(()));
        prop_assert!(d.payload_kg == 0.0 || (d.payload_kg > 0.0 && d.payload_kg <= draw::PAYLOAD_KG.1));
        prop_assert_eq!(&d, &Draw::sample(seed, index));
        // The plant it gives: positive masses, finite everything, SPEC §1's limits.
        let base = rbfst_plant::PlantConfig::default();
        let c = d.plant_config(&base);
        prop_assert!(c.arm.joints.iter().all(|j| j.mass > 0.0 && j.com.iter().all(|x| x.is_finite())));
        prop_assert!(c.armature_kgm2.iter().all(|&a| a > 0.0));
        prop_assert_eq!(c.torque_limits_nm, base.torque_limits_nm);
        prop_assert_eq!(c.disturbance_amplitude_nm, d.disturbance_amplitude_nm);
    }
}
