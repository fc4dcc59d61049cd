//! The paper's numbers (Jing et al., 2026), quoted as printed.

/// Table 1, ITAE per joint J1..J6 and Sum: (controller, per joint, sum). The paper's
/// scale (SPEC §4: the plain sum of t_k |e_k| at dt = 1 ms, without dt).
pub const TABLE1_ITAE: [(&str, [f64; 6], f64); 3] =
    [("rbf-stsmc", [0.0, 0.0, 0.2, 7.5, 82.6, 2.6], 93.0), ("smc", [0.0, 0.0, 0.9, 25.8, 639.9, 3.5], 670.1), ("rbf", [757.4, 425.4, 790.2, 11997.7, 12055.3, 7491.1], 33517.1)];
/// §4.2: total ITAE reduction of RBF-STSMC against SMC, %.
pub const ITAE_REDUCTION_VS_SMC_PCT: f64 = 86.1;
/// §4.2: ITAE reduction against SMC on joints 4 and 5, %.
pub const ITAE_REDUCTION_J4_J5_PCT: [f64; 2] = [70.9, 87.1];
/// §4.2: total ITAE reduction against pure RBF, %.
pub const ITAE_REDUCTION_VS_RBF_PCT: f64 = 99.7;
/// Table 2, RMSE (rad) per joint on the sinusoid: (controller, per joint).
pub const TABLE2_RMSE: [(&str, [f64; 6]); 3] =
    [("rbf", [0.169, 0.191, 0.515, 9.592, 2.454, 12.989]), ("smc", [0.000, 0.000, 0.000, 0.004, 0.016, 0.001]), ("rbf-stsmc", [0.000, 0.000, 0.000, 0.000, 0.003, 0.000])];
/// §4.2 (Fig. 5a): pure RBF steady-state errors of joints 4, 5, 6, rad.
pub const SS_RBF_J456: [f64; 3] = [0.7108, 0.8159, 0.4795];
/// §4.2 (Fig. 5a): pure RBF maximum errors of joints 4, 5, 6, rad.
pub const MAX_RBF_J456: [f64; 3] = [1.2001, 0.8865, 1.0151];
/// §4.2 (Fig. 5b): SMC steady-state errors of joints 4, 5, rad.
pub const SS_SMC_J45: [f64; 2] = [0.0011, 0.0077];
/// §4.2 (Fig. 5c): RBF-STSMC steady-state errors of joints 4, 5, rad.
pub const SS_RBFSTSMC_J45: [f64; 2] = [0.0005, 0.0017];
/// §4.2 (Fig. 6): RBF-STSMC max |s| of joints 4, 5, 6.
pub const MAX_S_RBFSTSMC_J456: [f64; 3] = [0.1483, 0.1152, 0.0592];
/// §4.2 (Fig. 6): SMC max |s| of joints 4, 5, 6.
pub const MAX_S_SMC_J456: [f64; 3] = [0.2703, 0.9733, 0.0639];
/// §4.2 (Fig. 7): peak torque, at joint 2, N m: RBF, SMC, RBF-STSMC.
pub const PEAK_TORQUE_J2: [(&str, f64); 3] = [("rbf", 63.13), ("smc", 62.13), ("rbf-stsmc", 62.24)];
/// §4.2 (Fig. 8): final ||W||_F: RBF, RBF-STSMC ("stabilizes at 0.12 after an initial 3.7 s
/// transient").
pub const WEIGHT_NORM_FINAL: [(&str, f64); 2] = [("rbf", 5.72), ("rbf-stsmc", 0.12)];
/// §4.2 (Fig. 9): steady-state Cartesian error, m: RBF, SMC, RBF-STSMC.
pub const EE_SS_ERROR_M: [(&str, f64); 3] = [("rbf", 0.1031), ("smc", 0.0007), ("rbf-stsmc", 0.0002)];
/// §4.2 (Fig. 9): pure RBF maximum Cartesian deviation, m.
pub const EE_MAX_RBF_M: f64 = 0.1444;
/// §4.1 (Fig. 3): disturbance amplitudes, N m, and the RMSE bound they stay under, rad.
pub const DISTURBANCE_SWEEP_NM: [f64; 3] = [0.1, 0.5, 2.0];
/// §4.1 (Fig. 3): "RMSE < 0.005 rad for disturbances up to at least 2.0 N m".
pub const DISTURBANCE_RMSE_BOUND: f64 = 0.005;
/// §4.1 (Fig. 4): W_max values.
pub const WMAX_SWEEP: [f64; 4] = [50.0, 100.0, 200.0, 400.0];
/// §4.1 (Fig. 4): "the average tracking RMSE remains 0.00054 rad".
pub const WMAX_MEAN_RMSE: f64 = 0.00054;
/// §4.2 (Table 2 text): every RBF-STSMC RMSE on the sinusoid below this, rad.
pub const SINE_RMSE_BOUND: f64 = 0.003;
