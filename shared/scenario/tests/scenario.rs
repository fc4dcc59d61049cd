//! CSV trajectories (bad input names the line), the spline's boundary values, and the
//! k-means RBF centres (deterministic, width = mean pairwise distance).

use rbfst_controller::{Quintic, Trajectory};
use rbfst_scenario::scenario::{rbf_centres, DesiredTrajectory, TableTrajectory};

#[test]
fn csv_trajectory_interpolates_and_differentiates() {
    let mut text = String::from("t,q1,q2,q3,q4,q5,q6\n# a comment\n");
    for k in 0..=100 {
        let t = k as f64 * 0.05;
        let q: Vec<String> = (0..6).map(|j| format!("{}", (t * (j as f64 + 1.0) * 0.3).sin())).collect();
        text += &format!("{t},{}\n", q.join(","));
    }
    let tr = TableTrajectory::from_csv("test.csv", &text).unwrap();
    assert_eq!(tr.duration(), 5.0);
    // Passes through the samples.
    let r = tr.sample(1.0);
    assert!((r.q[1] - (1.0f64 * 2.0 * 0.3).sin()).abs() < 1e-12);
    // Derivatives close to the analytic ones inside.
    for &t in &[0.7, 2.3, 4.1] {
        let r = tr.sample(t);
        for j in 0..6 {
            let w = (j as f64 + 1.0) * 0.3;
            assert!((r.qd[j] - w * (w * t).cos()).abs() < 1e-3, "qd joint {j} at {t}");
            assert!((r.qdd[j] + w * w * (w * t).sin()).abs() < 2e-2, "qdd joint {j} at {t}");
        }
    }
    // Held at rest outside the table.
    assert_eq!(tr.sample(-1.0).qd.norm(), 0.0);
    assert_eq!(tr.sample(9.0).q, tr.sample(5.0).q);
}

#[test]
fn bad_csv_names_the_line() {
    let cases = [
        ("0,0,0,0,0,0,0\n0.1,0,0,0,0,0\n", "line 2", "expected 7"),
        ("0,0,0,0,0,0,0\n0.1,0,0,abc,0,0,0\n", "line 2", "q3 = 'abc'"),
        ("0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0\n0.1,0,0,0,0,0,0\n", "line 3", "does not increase"),
        ("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,inf\n", "line 2", "not finite"),
        ("0,0,0,0,0,0,0\n", "line 1", "at least 2 samples"),
    ];
    for (text, line, msg) in cases {
        let e = TableTrajectory::from_csv("bad.csv", text).unwrap_err().to_string();
        assert!(e.contains("bad.csv") && e.contains(line) && e.contains(msg), "'{e}' should name {line} and say '{msg}'");
    }
    let e = DesiredTrajectory::from_name("/nonexistent/x.csv").unwrap_err().to_string();
    assert!(e.contains("/nonexistent/x.csv"), "{e}");
    let e = DesiredTrajectory::from_name("circle").unwrap_err().to_string();
    assert!(e.contains("unknown trajectory 'circle'"), "{e}");
}

#[test]
fn kmeans_centres_are_deterministic_and_width_is_mean_distance() {
    let q = Quintic::<f64>::paper();
    let (a, wa) = rbf_centres(&q, 120, 1e-3).unwrap();
    let (b, wb) = rbf_centres(&q, 120, 1e-3).unwrap();
    assert_eq!(a, b, "same centres run to run");
    assert_eq!(wa, wb);
    assert_eq!(a.len(), 120);
    let mut sum = 0.0;
    let mut n = 0;
    for i in 0..120 {
        for j in i + 1..120 {
            sum += (0..12).map(|k| (a[i][k] - a[j][k]).powi(2)).sum::<f64>().sqrt();
            n += 1;
        }
    }
    assert!((wa - sum / n as f64).abs() < 1e-12);
    // The centres lie on the desired states: every centre is close to some trajectory state.
    for c in &a {
        let best = (0..=1000)
            .map(|k| {
                let r = q.sample(k as f64 * 0.01);
                (0..6).map(|j| (c[j] - r.q[j]).powi(2) + (c[6 + j] - r.qd[j]).powi(2)).sum::<f64>().sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(best < 0.05, "centre {c:?} is {best} from the trajectory");
    }
}

/// `rbfst run` hands the controller process a centres cache (`--centres-cache`): a run from the
/// cache must equal one that computes the centres, to the bit. (serde_json's default float
/// parser is not correctly rounded, and a cached run differed from a computed one in the last
/// bits until the workspace enabled its `float_roundtrip` feature.)
#[test]
fn cached_centres_equal_computed_ones_to_the_bit() {
    use rbfst_scenario::scenario::rbf_centres_cached;
    let q = Quintic::<f64>::paper();
    let dir = std::env::temp_dir().join(format!("rbfst-centres-cache-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cache = dir.join("centres.json");
    let _ = std::fs::remove_file(&cache);
    let (computed, w0) = rbf_centres(&q, 120, 1e-3).unwrap();
    let (first, w1) = rbf_centres_cached(&q, 120, 1e-3, &cache).unwrap();
    assert!(cache.exists(), "the cache file was written");
    let (cached, w2) = rbf_centres_cached(&q, 120, 1e-3, &cache).unwrap();
    let bits = |v: &[[f64; 12]]| v.iter().flat_map(|r| r.iter().map(|x| x.to_bits())).collect::<Vec<u64>>();
    assert_eq!(bits(&first), bits(&computed));
    assert_eq!(bits(&cached), bits(&computed), "centres read back from the cache differ from the computed ones");
    assert_eq!(w2.to_bits(), w0.to_bits());
    assert_eq!(w1.to_bits(), w0.to_bits());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The cache is keyed by the samples themselves: another span of the trajectory is not served
/// the cached centres of the whole, and a damaged file is recomputed, with the same bits.
#[test]
fn the_centres_cache_is_keyed_by_the_data_and_survives_damage() {
    use rbfst_scenario::scenario::{rbf_centres_cached, RunSpan};
    let q = Quintic::<f64>::paper();
    let dir = std::env::temp_dir().join(format!("rbfst-centres-key-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cache = dir.join("centres.json");
    let whole = rbf_centres_cached(&q, 120, 1e-3, &cache).unwrap();
    let span = RunSpan::new(&q, Some(12.0));
    assert_eq!(rbf_centres_cached(&span, 120, 1e-3, &cache).unwrap(), rbf_centres(&span, 120, 1e-3).unwrap(), "another span, another key");
    for damage in ["", "{", "{\"key\": 1}", "not json at all"] {
        std::fs::write(&cache, damage).unwrap();
        assert_eq!(rbf_centres_cached(&q, 120, 1e-3, &cache).unwrap(), whole, "damaged cache {damage:?}");
    }
    let text = std::fs::read_to_string(&cache).unwrap();
    std::fs::write(&cache, text.replacen("\"centres\":[[", "\"centres\":[[1.0,", 1)).unwrap();
    assert_eq!(rbf_centres_cached(&q, 120, 1e-3, &cache).unwrap(), whole, "a row of 13 values is not read back");
    let _ = std::fs::remove_dir_all(&dir);
}

/// FNV-1a over the bits of the centres and the width.
fn bits_hash(c: &[[f64; 12]], width: f64) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    for x in c.iter().flatten().chain(std::iter::once(&width)) {
        for b in x.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100000001b3);
        }
    }
    h
}

/// The centres are the same bits on every machine: the hull coordinates (the quintic's plane),
/// k-means++ from a fixed seed, Lloyd with
/// Hamerly's bounds, every sum in one written order, no FMA, no threads, and the sinusoid's
/// sin/cos through libm (the core's `Real::sin_cos_`), never the platform's libm. These hashes were
/// computed on the project's x86-64 VM; any other machine (or a change of the algorithm, which
/// changes REPORT.md's numbers: say so in its changelog) must give the same.
#[test]
fn kmeans_centres_are_the_same_bits_on_every_machine() {
    for (name, want) in [("quintic", 0x0627f6e607c87d9cu64), ("sine", 0xc76037c728a57202u64)] {
        let traj = DesiredTrajectory::from_name(name).unwrap();
        let (c, w) = rbf_centres(&traj, 120, 1e-3).unwrap();
        assert_eq!(bits_hash(&c, w), want, "{name}: centres hash 0x{:016x}", bits_hash(&c, w));
    }
}

/// The k-means samples are every 10 ms (KMEANS_SAMPLE_S) on the 10 s trajectories, denser on a
/// short one, and the states move between two of them by far less than the centres are apart:
/// the samples in between would add no shape (docs/performance.md, "The centres").
#[test]
fn kmeans_samples_are_dense_against_the_centres() {
    use rbfst_scenario::kmeans::dist2;
    use rbfst_scenario::scenario::{kmeans_data, kmeans_spacing_s, KMEANS_SAMPLES_PER_CENTRE, KMEANS_SAMPLE_MIN_S, KMEANS_SAMPLE_S};
    assert_eq!(kmeans_spacing_s(10.0, 1e-3, 120), KMEANS_SAMPLE_S);
    assert_eq!(kmeans_spacing_s(10.0, 1e-4, 120), KMEANS_SAMPLE_S, "the rate does not change the samples");
    assert_eq!(kmeans_spacing_s(10.0, 0.05, 120), 0.05, "never denser than the control period");
    assert_eq!(kmeans_spacing_s(0.1, 1e-4, 120), KMEANS_SAMPLE_MIN_S, "never denser than 1 ms");
    let short = kmeans_spacing_s(2.0, 1e-3, 120);
    assert!(short < KMEANS_SAMPLE_S && 2.0 / short >= (KMEANS_SAMPLES_PER_CENTRE * 120) as f64 - 1e-9, "{short}");
    for name in ["quintic", "sine"] {
        let traj = DesiredTrajectory::from_name(name).unwrap();
        let pts = kmeans_data(&traj, kmeans_spacing_s(traj.duration(), 1e-3, 120)).unwrap();
        assert_eq!(pts.len(), 1001, "{name}");
        let step = pts.windows(2).map(|w| dist2(&w[0], &w[1]).sqrt()).fold(0.0, f64::max);
        let (c, _) = rbf_centres(&traj, 120, 1e-3).unwrap();
        let nearest: Vec<f64> = c.iter().enumerate().map(|(i, a)| c.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, b)| dist2(a, b).sqrt()).fold(f64::INFINITY, f64::min)).collect();
        let spacing = nearest.iter().sum::<f64>() / nearest.len() as f64;
        eprintln!("{name}: largest 10 ms step {step:.4}, mean nearest-centre distance {spacing:.4}, ratio {:.3}", step / spacing);
        assert!(step < 0.25 * spacing, "{name}: a 10 ms step of {step} against centres {spacing} apart");
    }
}

/// The quintic's states lie in a plane ([q0, 0] + p [D, 0] + p' [0, D]) and so do means of
/// them: the network's subspace rank is 2, which the controller's step cost relies on.
#[test]
fn quintic_centres_lie_in_a_plane() {
    let (c, w) = rbf_centres(&Quintic::<f64>::paper(), 120, 1e-3).unwrap();
    let arr: [[f64; 12]; 120] = c.try_into().unwrap();
    let net = rbfst_controller::RbfNetwork::new(arr, w).unwrap();
    assert_eq!(rbfst_kernels::subspace::SubspaceBasis::new(&net).rank(), 2);
}

/// A trajectory whose duration is given, and which must not be sampled when `panics`.
struct Probe {
    duration: f64,
    panics: bool,
}

impl Trajectory<f64> for Probe {
    fn sample(&self, t: f64) -> rbfst_controller::Reference<f64> {
        assert!(!self.panics, "sampled at t = {t}");
        Quintic::<f64>::paper().sample(t % 10.0)
    }
    fn duration(&self) -> f64 {
        self.duration
    }
}

/// SMC and STSMC have no RBF term: configuring them samples no trajectory and clusters nothing.
#[test]
fn smc_and_stsmc_compute_no_centres() {
    use rbfst_controller::{ControllerKind, Gains};
    use rbfst_scenario::scenario::build_controller;
    let never = Probe { duration: 10.0, panics: true };
    for kind in [ControllerKind::Smc, ControllerKind::Stsmc] {
        assert!(build_controller(kind, &rbfst_controller::Model::ur10(), &Gains::default(), &never, 1e-3).is_ok(), "{kind:?}");
    }
}

/// Hostile input: a CSV whose last time is huge or whose step is 1e-300 is refused with the
/// file, the line, the field, the value and the accepted range; a trajectory of any duration
/// gets a bounded number of k-means samples or a refusal, never an unbounded allocation.
#[test]
fn hostile_durations_and_steps_are_refused_or_bounded() {
    let row = |t: &str| format!("{t},0,-1.5,0,-1.5,0,0\n");
    let e = TableTrajectory::from_csv("huge.csv", &(row("0") + &row("1e300"))).unwrap_err().to_string();
    assert!(e.contains("huge.csv") && e.contains("line 2") && e.contains("t = 1e300") && e.contains("|t| <= 86400 s"), "{e}");
    let e = TableTrajectory::from_csv("tiny.csv", &(row("0") + &row("1e-300"))).unwrap_err().to_string();
    assert!(e.contains("tiny.csv") && e.contains("line 2") && e.contains("1e-300") && e.contains("steps >= 1e-6 s"), "{e}");
    for d in [f64::INFINITY, f64::NAN, 1e300, -1.0, 86_400.5] {
        let e = rbf_centres(&Probe { duration: d, panics: false }, 120, 1e-3).unwrap_err().to_string();
        assert!(e.contains("trajectory duration") && e.contains("0 <= duration <= 86400 s"), "{d}: {e}");
    }
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let e = rbf_centres(&Quintic::<f64>::paper(), 120, dt).unwrap_err().to_string();
        assert!(e.contains("sample period") && e.contains("> 0 s"), "{dt}: {e}");
    }
    // A day-long trajectory: at most KMEANS_MAX_SAMPLES + 1 samples, whatever dt.
    let pts = rbfst_scenario::scenario::kmeans_data(&Probe { duration: 86_400.0, panics: false }, 1e-6).unwrap();
    assert_eq!(pts.len(), rbfst_scenario::scenario::KMEANS_MAX_SAMPLES + 1);
    // A constant trajectory has too few distinct states for 120 centres: an error, no panic.
    let flat = TableTrajectory::from_csv("flat.csv", &(row("0") + &row("1"))).unwrap();
    let e = rbf_centres(&flat, 120, 1e-3).unwrap_err().to_string();
    assert!(e.contains("distinct states"), "{e}");
}

/// A long trajectory run for less than its length is clustered over the part the run covers:
/// the samples stop at the run's duration (a trajectory that panics past it is never sampled
/// there), the centres are those of the trajectory cut at that time, and a run of the whole
/// length (or longer, or `None`) clusters exactly the whole trajectory.
#[test]
fn the_centres_cover_the_run_not_the_whole_file() {
    use rbfst_scenario::scenario::{kmeans_data, RunSpan};
    /// The quintic looped over `duration`, panicking if sampled after `stop`.
    struct Guarded {
        duration: f64,
        stop: f64,
    }
    impl Trajectory<f64> for Guarded {
        fn sample(&self, t: f64) -> rbfst_controller::Reference<f64> {
            assert!(t <= self.stop, "sampled at t = {t} past the run's end {}", self.stop);
            Quintic::<f64>::paper().sample(t % 10.0)
        }
        fn duration(&self) -> f64 {
            self.duration
        }
    }
    let long = Guarded { duration: 80_000.0, stop: 10.0 };
    let span = RunSpan::new(&long, Some(10.0));
    assert_eq!(kmeans_data(&span, 1e-3).unwrap().len(), 10_001);
    let cut = Guarded { duration: 10.0, stop: 10.0 };
    assert_eq!(rbf_centres(&span, 120, 1e-3).unwrap(), rbf_centres(&cut, 120, 1e-3).unwrap());
    let q = Quintic::<f64>::paper();
    let whole = rbf_centres(&q, 120, 1e-3).unwrap();
    // A run shorter than 10 s clusters as a 10 s one (a 1 ms start-up check has 120 centres).
    for until in [None, Some(0.001), Some(3.0), Some(10.0), Some(1e6)] {
        assert_eq!(rbf_centres(&RunSpan::new(&q, until), 120, 1e-3).unwrap(), whole, "{until:?}");
    }
}
