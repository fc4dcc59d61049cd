//! Plain configuration data shared by the processes and tools: the true plant's parameters
//! (SPEC §1). The plant crate turns them into a model; everything here is data + validation.

use rbfst_controller::model::ModelData;
use rbfst_controller::{NJ, TORQUE_LIMITS_NM};
use serde::{Deserialize, Serialize};

/// Parameter errors of the true plant relative to the nominal model (SPEC §1, paper §4.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// Factor on each link's mass.
    pub mass_scale: [f64; NJ],
    /// Shift of each link's centre of mass, in the link's own (joint) frame, m.
    pub com_shift_m: [[f64; 3]; NJ],
    /// Factor on each link's rotational inertia about its centre of mass.
    pub inertia_scale: [f64; NJ],
}

impl Perturbation {
    /// The paper's: links of joints 2 and 3 get mass x1.2 and com +0.01 m along their own x;
    /// every link's inertia x1.05 except the last.
    pub fn paper() -> Self {
        Perturbation {
            mass_scale: [1.0, 1.2, 1.2, 1.0, 1.0, 1.0],
            com_shift_m: [[0.0; 3], [0.01, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0; 3], [0.0; 3], [0.0; 3]],
            inertia_scale: [1.05, 1.05, 1.05, 1.05, 1.05, 1.0],
        }
    }
    /// No perturbation: the plant equals the nominal model.
    pub fn none() -> Self {
        Perturbation { mass_scale: [1.0; NJ], com_shift_m: [[0.0; 3]; NJ], inertia_scale: [1.0; NJ] }
    }
}

impl Default for Perturbation {
    fn default() -> Self {
        Self::paper()
    }
}

/// Joint friction of the paper, on the left-hand side of eq. (1):
/// `tau_f = c1 + c2 qd + c3 / (1 + exp(-c4 (qd + c5)))`, N m (the paper prints `c1 + c1 qd`:
/// a typo, SPEC §1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    /// `[c1, c2, c3, c4, c5]` per joint, as identified in the paper (§4.1).
    pub coefficients: [[f64; 5]; NJ],
}

impl Friction {
    /// The paper's coefficients, used exactly.
    pub fn paper() -> Self {
        Friction {
            coefficients: [
                [1.064, -1.006, 2.050, 7.946, -0.018],
                [0.994, 0.956, -2.401, -59.953, -0.001],
                [0.679, -0.812, 1.647, 19.825, -0.005],
                [0.315, -0.176, 0.468, 134.898, -0.018],
                [0.224, -0.192, 0.476, 331.442, -0.011],
                [0.235, -0.245, 0.598, 459.193, -0.013],
            ],
        }
    }
    /// No friction.
    pub fn none() -> Self {
        Friction { coefficients: [[0.0; 5]; NJ] }
    }
}

impl Default for Friction {
    fn default() -> Self {
        Self::paper()
    }
}

/// How the plant integrates its ODE over one control period (SPEC §1; docs/integration.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Kutta's third-order Runge-Kutta method: three dynamics evaluations per step, one step
    /// per 1 ms control period. The default.
    #[default]
    Rk3,
    /// Classical fourth-order Runge-Kutta: four evaluations per step, four steps per 1 ms
    /// control period. The reference.
    Rk4,
}

impl Integrator {
    /// The CLI name: `rk3`, `rk4`.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Rk3 => "rk3",
            Integrator::Rk4 => "rk4",
        }
    }
    /// Parses a CLI name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "rk3" => Some(Integrator::Rk3),
            "rk4" => Some(Integrator::Rk4),
            _ => None,
        }
    }
    /// Steps per 1 ms control period that the scheme is validated with (docs/integration.md):
    /// 1 for RK3, 4 for RK4.
    pub fn default_substeps(self) -> u32 {
        match self {
            Integrator::Rk3 => 1,
            Integrator::Rk4 => 4,
        }
    }
}

/// Everything the plant needs: the arm it perturbs and the rest of SPEC §1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// The nominal arm the true plant perturbs (SPEC §1): the configuration's `robot`, the
    /// UR10 by default. Not a file key (`robot`, `urdf`, `calibration` choose it).
    #[serde(skip)]
    pub arm: ModelData,
    /// The arm's joint speed limits, rad/s: beyond one the safety system makes a protective
    /// stop (`rbfst_plant::limits`). The chosen arm's (the UR10's datasheet values by default).
    #[serde(skip)]
    pub speed_limits_rad_s: [f64; NJ],
    /// Parameter errors.
    pub perturbation: Perturbation,
    /// Joint friction.
    pub friction: Friction,
    /// Disturbance amplitude A of `tau_d = A sin(2 pi f t)` on every joint, N m.
    pub disturbance_amplitude_nm: f64,
    /// Disturbance frequency f, Hz (the paper's 1 Hz).
    pub disturbance_frequency_hz: f64,
    /// Saturation of every applied torque, N m.
    pub torque_limits_nm: [f64; NJ],
    /// Integration scheme.
    pub integrator: Integrator,
    /// Integrator steps per control period (`integrator.default_substeps()` by default:
    /// 1 for RK3, 4 for RK4; docs/integration.md).
    pub substeps: u32,
    /// Joint damping of the safe state, N m s/rad.
    pub safe_damping_nms: [f64; NJ],
    /// Time from entering the safe state until the holding brakes engage, s: zero torque with
    /// joint damping meanwhile, then every joint is held at rest where it is until torques
    /// resume (the plant loop's model of the UR's brakes).
    pub brake_delay_s: f64,
    /// Armature of every joint, kg m^2 (the same as the nominal model's by default).
    pub armature_kgm2: [f64; NJ],
}

impl PlantConfig {
    /// This configuration with another integrator, at that integrator's validated step count.
    pub fn with_integrator(mut self, integrator: Integrator) -> Self {
        self.integrator = integrator;
        self.substeps = integrator.default_substeps();
        self
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            arm: rbfst_controller::ur10_data::UR10,
            speed_limits_rad_s: rbfst_urdf::UR10_SPEED_LIMITS_RAD_S,
            perturbation: Perturbation::paper(),
            friction: Friction::paper(),
            disturbance_amplitude_nm: 0.5,
            disturbance_frequency_hz: 1.0,
            torque_limits_nm: TORQUE_LIMITS_NM,
            integrator: Integrator::Rk3,
            substeps: Integrator::Rk3.default_substeps(),
            safe_damping_nms: [50.0, 50.0, 30.0, 10.0, 10.0, 10.0],
            brake_delay_s: 0.05,
            armature_kgm2: [rbfst_controller::DEFAULT_ARMATURE_KGM2; NJ],
        }
    }
}
