//! RBF-STSMC (eqs. 4, 6, 7, 8) and the baselines SMC, RBF and STSMC (SPEC §2), behind one
//! interface: [`JointController::step`]`(t, state, reference) -> Torque`.
//!
//! Lifecycle as ros2_control has it: `configure` is [`SlidingModeController::new`] (validating
//! constructor, may be called off the real-time path), [`JointController::activate`] resets
//! from the measured state, [`JointController::step`] is the real-time update,
//! [`JointController::deactivate`] returns the safe torque.
//!
//! Discretisation (explicit Euler, the paper's): at step k, with `dt_k = t_k - t_{k-1}` taken
//! from the samples' times, the states are first advanced with the previous step's
//! sliding variable and basis — `v_k = clamp(v_{k-1} - beta sign(s_{k-1}) dt_k)` and
//! `W_k = P(W_{k-1} + dt_k Gamma Phi_{k-1} s_{k-1}^T)` — then the torque of step k is
//! computed from `v_k` and `W_k`. A `dt` that is not finite, not positive or larger than
//! `dt_max` skips the integration (a gap in the samples freezes the integrators: no wind-up).
//! `sign(0) = 0`.

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use crate::dynamics::{self, Workspace};
use crate::rbf::{RbfError, RbfNetwork, Weights, RBF_INPUTS};
use crate::trajectory::Reference;
use crate::{JointVec, Model, Real, NJ};

/// Which control law (SPEC §2). All share the nominal feedforward of eq. (6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// RBF network + super-twisting (the paper's).
    RbfStsmc,
    /// Classical SMC: `u = -K sign(s)`, no RBF.
    Smc,
    /// RBF network and adaptive law only, no robust term.
    Rbf,
    /// Super-twisting only (the ablation: what the RBF contributes).
    Stsmc,
}

impl ControllerKind {
    /// The CLI name: `rbf-stsmc`, `smc`, `rbf`, `stsmc`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::RbfStsmc => "rbf-stsmc",
            ControllerKind::Smc => "smc",
            ControllerKind::Rbf => "rbf",
            ControllerKind::Stsmc => "stsmc",
        }
    }
    /// Parses a CLI name.
    pub fn from_name(s: &str) -> Option<Self> {
        Some(match s {
            "rbf-stsmc" => ControllerKind::RbfStsmc,
            "smc" => ControllerKind::Smc,
            "rbf" => ControllerKind::Rbf,
            "stsmc" => ControllerKind::Stsmc,
            _ => return None,
        })
    }
    /// All four, in the order of the reports.
    pub const ALL: [ControllerKind; 4] = [ControllerKind::RbfStsmc, ControllerKind::Smc, ControllerKind::Rbf, ControllerKind::Stsmc];
    fn uses_rbf(self) -> bool {
        matches!(self, ControllerKind::RbfStsmc | ControllerKind::Rbf)
    }
    fn uses_super_twisting(self) -> bool {
        matches!(self, ControllerKind::RbfStsmc | ControllerKind::Stsmc)
    }
}

/// A bad parameter: the field and the value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    /// A gain or limit that must be positive and finite is not.
    NotPositive {
        /// Parameter name (`lambda`, `alpha`, ...).
        field: &'static str,
        /// Joint or node index, if it is an array.
        index: Option<usize>,
        /// The offending value.
        value: f64,
    },
    /// A parameter that must be finite is not (e.g. a centre coordinate).
    NotFinite {
        /// Parameter name.
        field: &'static str,
        /// Index in the array.
        index: Option<usize>,
        /// The offending value.
        value: f64,
    },
    /// An array of the wrong length.
    WrongLength {
        /// Parameter name.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ParamError::NotPositive { field, index: Some(i), value } => write!(f, "{field}[{i}] = {value}: must be positive and finite"),
            ParamError::NotPositive { field, index: None, value } => write!(f, "{field} = {value}: must be positive and finite"),
            ParamError::NotFinite { field, index: Some(i), value } => write!(f, "{field}[{i}] = {value}: must be finite"),
            ParamError::NotFinite { field, index: None, value } => write!(f, "{field} = {value}: must be finite"),
            ParamError::WrongLength { field, expected, got } => write!(f, "{field}: expected {expected} values, got {got}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}

/// Why [`SlidingModeController::init_in_place`] refused its configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConfigError {
    /// A gain or limit (see [`ParamError`]).
    Gains(ParamError),
    /// The RBF centres or width (see [`RbfError`]).
    Rbf(RbfError),
}

impl From<ParamError> for ConfigError {
    fn from(e: ParamError) -> Self {
        ConfigError::Gains(e)
    }
}

impl From<RbfError> for ConfigError {
    fn from(e: RbfError) -> Self {
        ConfigError::Rbf(e)
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Gains(e) => e.fmt(f),
            ConfigError::Rbf(e) => e.fmt(f),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ConfigError {}

/// Gains and limits of the controllers, as plain numbers (f64, validated by [`Gains::validate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Gains {
    /// Lambda of eq. (4), 1/s.
    pub lambda: [f64; NJ],
    /// alpha of eq. (7), (rad/s^2) / sqrt(rad/s).
    pub alpha: [f64; NJ],
    /// beta of eq. (7), rad/s^3.
    pub beta: [f64; NJ],
    /// K of the SMC baseline, rad/s^2 (SPEC: K = alpha by default).
    pub smc_gain: [f64; NJ],
    /// Gamma = gamma I of eq. (8).
    pub gamma: f64,
    /// W_max of eq. (8).
    pub w_max: f64,
    /// Clamp on the super-twisting integral v (the paper's "±100 N m"; v is in the units of u_st).
    pub v_clamp: f64,
    /// Largest sample interval that is integrated, s; longer gaps freeze v and W.
    pub dt_max_s: f64,
    /// Output torque limits, N m.
    pub torque_limits_nm: [f64; NJ],
    /// |q| above this is an out-of-range state, rad.
    pub q_max_rad: [f64; NJ],
    /// |qd| above this is an out-of-range state, rad/s.
    pub qd_max_rad_s: [f64; NJ],
}

impl Default for Gains {
    /// The paper's section 4.1 values.
    fn default() -> Self {
        Gains {
            lambda: [30.0, 30.0, 30.0, 25.0, 25.0, 40.0],
            alpha: [10.0, 10.0, 10.0, 25.0, 25.0, 80.0],
            beta: [20.0, 20.0, 20.0, 50.0, 50.0, 150.0],
            smc_gain: [10.0, 10.0, 10.0, 25.0, 25.0, 80.0],
            gamma: 0.5,
            w_max: 200.0,
            v_clamp: 100.0,
            dt_max_s: 0.02,
            torque_limits_nm: crate::TORQUE_LIMITS_NM,
            // UR10 joint ranges (±2 pi, elbow ±pi) with a 0.2 rad margin.
            q_max_rad: [6.4832, 6.4832, 3.3416, 6.4832, 6.4832, 6.4832],
            // Twice the UR10 joint speed limits.
            qd_max_rad_s: [4.32, 4.32, 6.3, 6.4, 6.4, 6.4],
        }
    }
}

fn positive(field: &'static str, index: Option<usize>, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::NotPositive { field, index, value })
    }
}

fn positive_all(field: &'static str, v: &[f64]) -> Result<(), ParamError> {
    v.iter().enumerate().try_for_each(|(i, &x)| positive(field, Some(i), x))
}

impl Gains {
    /// Refuses non-positive or non-finite gains and limits, naming the field and value.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive_all("lambda", &self.lambda)?;
        positive_all("alpha", &self.alpha)?;
        positive_all("beta", &self.beta)?;
        positive_all("smc_gain", &self.smc_gain)?;
        positive("gamma", None, self.gamma)?;
        positive("w_max", None, self.w_max)?;
        positive("v_clamp", None, self.v_clamp)?;
        positive("dt_max_s", None, self.dt_max_s)?;
        positive_all("torque_limits_nm", &self.torque_limits_nm)?;
        positive_all("q_max_rad", &self.q_max_rad)?;
        positive_all("qd_max_rad_s", &self.qd_max_rad_s)?;
        Ok(())
    }

    /// Builds gains from slices (config files), checking each length first.
    pub fn from_slices(lambda: &[f64], alpha: &[f64], beta: &[f64], smc_gain: &[f64]) -> Result<[[f64; NJ]; 4], ParamError> {
        let arr = |field: &'static str, v: &[f64]| -> Result<[f64; NJ], ParamError> {
            v.try_into().map_err(|_| ParamError::WrongLength { field, expected: NJ, got: v.len() })
        };
        Ok([arr("lambda", lambda)?, arr("alpha", alpha)?, arr("beta", beta)?, arr("smc_gain", smc_gain)?])
    }
}

/// Measured joint state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State<T: Real> {
    /// q, rad.
    pub q: JointVec<T>,
    /// qd, rad/s.
    pub qd: JointVec<T>,
}

/// Status bits of a [`Torque`] (the same values travel in the torque sample's flags).
pub mod flags {
    /// The state had a NaN or infinite entry: safe torque returned.
    pub const FAULT_NONFINITE_STATE: u32 = 1 << 0;
    /// The state was outside the joint ranges: safe torque returned.
    pub const FAULT_OUT_OF_RANGE: u32 = 1 << 1;
    /// The reference had a NaN or infinite entry: safe torque returned.
    pub const FAULT_NONFINITE_REFERENCE: u32 = 1 << 2;
    /// The computed torque was not finite (cannot happen on valid input): safe torque returned.
    pub const FAULT_NONFINITE_TORQUE: u32 = 1 << 3;
    /// The output is the safe torque.
    pub const SAFE_TORQUE: u32 = 1 << 4;
    /// At least one joint's torque was clamped to its limit.
    pub const SATURATED: u32 = 1 << 5;
    /// The integrators were not advanced this step (first step, gap, bad dt, or a fault).
    pub const INTEGRATION_SKIPPED: u32 = 1 << 6;
    /// The weights were projected back onto the W_max ball this step.
    pub const PROJECTED: u32 = 1 << 7;
    /// The controller is not active.
    pub const INACTIVE: u32 = 1 << 8;
}

/// The small report of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report<T: Real> {
    /// Sliding variable s of eq. (4), rad/s.
    pub s: JointVec<T>,
    /// Tracking error e = q - q_d, rad.
    pub e: JointVec<T>,
    /// ||W||_F after this step's update.
    pub weight_norm: T,
    /// Saturated joints, bit i = joint i.
    pub saturated_mask: u8,
    /// [`flags`] bits.
    pub flags: u32,
}

/// The output of one step: torque (N m) and report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Torque<T: Real> {
    /// Joint torques, N m, within the limits and always finite.
    pub tau: JointVec<T>,
    /// What happened.
    pub report: Report<T>,
}

/// One interface for every controller: loops, simulations and benchmarks take any of them.
pub trait JointController<T: Real> {
    /// Resets the internal states (v = 0, W = 0) from the measured state at time `t` (s).
    /// Real-time safe.
    fn activate(&mut self, t: T, state: &State<T>);
    /// The real-time update: torque for the measured `state` at time `t` (s) tracking
    /// `reference`. Real-time safe: no allocation, no panics, bounded and input-independent
    /// work; any input gives a finite torque within the limits.
    fn step(&mut self, t: T, state: &State<T>, reference: &Reference<T>) -> Torque<T>;
    /// Leaves the active state; returns the safe torque. Real-time safe.
    fn deactivate(&mut self) -> Torque<T>;
}

/// `sign(x)` with `sign(0) = 0` (and NaN → 0).
#[inline]
pub fn sign<T: Real>(x: T) -> T {
    if x > T::zero() {
        T::one()
    } else if x < T::zero() {
        -T::one()
    } else {
        T::zero()
    }
}

/// `x` clamped to `[-l, l]` by comparisons (no fmaxf/fminf calls on an FPU without VMAXNM);
/// NaN gives `-l`... as `max(-l).min(l)` gives.
#[inline]
fn clamp<T: Real>(x: T, l: T) -> T {
    let y = if x > -l { x } else { -l };
    if y < l { y } else { l }
}

/// Sliding surface of eq. (4): `s = ed + Lambda e`, with `e = q - q_d`, `ed = qd - qd_d`.
/// Real-time safe.
#[inline]
pub fn sliding_surface<T: Real>(lambda: &JointVec<T>, state: &State<T>, r: &Reference<T>) -> (JointVec<T>, JointVec<T>, JointVec<T>) {
    let e = state.q - r.q;
    let ed = state.qd - r.qd;
    (ed + lambda.component_mul(&e), e, ed)
}

/// Super-twisting term of eq. (7): `u_st = -alpha |s|^(1/2) sign(s) + v`. Real-time safe.
#[inline]
pub fn super_twisting<T: Real>(alpha: &JointVec<T>, s: &JointVec<T>, v: &JointVec<T>) -> JointVec<T> {
    JointVec::from_fn(|i, _| -alpha[i] * s[i].abs().sqrt_() * sign(s[i]) + v[i])
}

/// One Euler step of `v' = -beta sign(s)`, then the clamp `|v| <= v_clamp`. Real-time safe.
#[inline]
pub fn super_twisting_integral<T: Real>(v: &mut JointVec<T>, beta: &JointVec<T>, s: &JointVec<T>, dt: T, v_clamp: T) {
    for i in 0..NJ {
        v[i] = clamp(v[i] - beta[i] * sign(s[i]) * dt, v_clamp);
    }
}

/// RBF-STSMC and its baselines, with an RBF of `N` nodes. Model + workspace + states.
#[derive(Clone, Debug)]
#[repr(C)]
pub struct SlidingModeController<T: Real, const N: usize> {
    kind: ControllerKind,
    model: Model<T>,
    ws: Workspace<T>,
    lambda: JointVec<T>,
    alpha: JointVec<T>,
    beta: JointVec<T>,
    smc_gain: JointVec<T>,
    gamma: T,
    w_max: T,
    v_clamp: T,
    dt_max: T,
    torque_limits: JointVec<T>,
    q_max: JointVec<T>,
    qd_max: JointVec<T>,
    // States.
    active: bool,
    v: JointVec<T>,
    prev: usize,
    /// `||phi[i]||^2` of the two buffers (the recurrence's `||a||^2`).
    phi_sq: [T; 2],
    /// `W^T Phi` of the last RBF term, with the W and Phi it was computed from (f_{k-1}).
    f_prev: JointVec<T>,
    /// ||W||_F^2 by the recurrence of eq. (8)'s Euler step (see `rbf_term`), and a bound on
    /// its distance from the exact ||W||_F^2 of the stored W.
    nsq: T,
    nsq_err: T,
    /// `(N + 16) eps`: the rounding of one step of the recurrence, relative (see `rbf_term`).
    nsq_err_coef: T,
    /// `W_max^2 (1 - 8 eps)`: the recurrence is trusted below this, with its error bound.
    nsq_limit: T,
    weight_norm: T,
    s_prev: JointVec<T>,
    t_prev: T,
    have_prev: bool,
    // The N-sized arrays last (repr(C), the order as written): with the compiler's own
    // layout the model and workspace landed behind them and the Cortex-M4F step took 350
    // cycles more (address arithmetic where an immediate offset did before; measured with
    // `run-qemu --profile`).
    weights: Weights<T, N>,
    /// Phi of the last two steps: `phi[prev]` is the previous step's basis (the adaptive
    /// law's), the other buffer receives this step's. Swapping the index replaces a copy.
    phi: [nalgebra::SVector<T, N>; 2],
    rbf: RbfNetwork<T, N>,
}

fn jv<T: Real>(a: &[f64; NJ]) -> JointVec<T> {
    JointVec::from(a.map(T::c))
}

impl<T: Real, const N: usize> SlidingModeController<T, N> {
    /// Configure: validates the gains, takes the nominal model and the RBF centres/width.
    /// Not on the real-time path (but allocation-free). Returns the controller by value (it
    /// holds the network, W and two Phi: 84 B x N + 2.1 KB in f32); on a small stack use
    /// [`SlidingModeController::init_in_place`].
    pub fn new(kind: ControllerKind, model: Model<T>, gains: &Gains, rbf: RbfNetwork<T, N>) -> Result<Self, ParamError> {
        gains.validate()?;
        let mut slot = MaybeUninit::<Self>::uninit();
        let p = slot.as_mut_ptr();
        // SAFETY: `rbf` is written here, every other field by `write_fields`; no reference to
        // the uninitialised slot is made before.
        unsafe {
            addr_of_mut!((*p).rbf).write(rbf);
            Self::write_fields(p, kind, &model, gains);
            Ok(slot.assume_init())
        }
    }

    /// Configure in place: what [`SlidingModeController::new`] does, plus the validation and
    /// construction of the RBF network from its centres and width, written directly into
    /// `slot` (e.g. a `static` on a microcontroller), without a temporary copy of the
    /// controller or the network on the stack. On `Err` the slot is left uninitialised.
    /// Not on the real-time path (allocation-free).
    pub fn init_in_place<'a>(
        slot: &'a mut MaybeUninit<Self>,
        kind: ControllerKind,
        model: &Model<T>,
        gains: &Gains,
        centres: &[[T; RBF_INPUTS]; N],
        width: T,
    ) -> Result<&'a mut Self, ConfigError> {
        gains.validate()?;
        RbfNetwork::<T, N>::validate(centres, width)?;
        let p = slot.as_mut_ptr();
        // SAFETY: the network is built in its field (MaybeUninit<X> has the layout of X, and
        // the field is not yet initialised), every other field by `write_fields`.
        unsafe {
            let rbf = &mut *(addr_of_mut!((*p).rbf) as *mut MaybeUninit<RbfNetwork<T, N>>);
            RbfNetwork::init_in_place(rbf, centres, width)?;
            Self::write_fields(p, kind, model, gains);
            Ok(slot.assume_init_mut())
        }
    }

    /// Writes every field but `rbf` of the controller at `p`, large arrays element by element
    /// (no temporaries of their size).
    ///
    /// # Safety
    /// `p` must be valid for writes of one `Self`.
    unsafe fn write_fields(p: *mut Self, kind: ControllerKind, model: &Model<T>, gains: &Gains) {
        // Keeps this list complete: a new field fails to compile here until it is written below.
        #[allow(dead_code)]
        fn all_fields<T: Real, const N: usize>(c: &SlidingModeController<T, N>) {
            let SlidingModeController {
                kind: _,
                model: _,
                ws: _,
                rbf: _,
                lambda: _,
                alpha: _,
                beta: _,
                smc_gain: _,
                gamma: _,
                w_max: _,
                v_clamp: _,
                dt_max: _,
                torque_limits: _,
                q_max: _,
                qd_max: _,
                active: _,
                weights: _,
                v: _,
                phi: _,
                prev: _,
                phi_sq: _,
                f_prev: _,
                nsq: _,
                nsq_err: _,
                nsq_err_coef: _,
                nsq_limit: _,
                weight_norm: _,
                s_prev: _,
                t_prev: _,
                have_prev: _,
            } = c;
        }
        // SAFETY (all writes): fields of the valid-for-writes `*p`, through raw pointers.
        unsafe {
            addr_of_mut!((*p).kind).write(kind);
            addr_of_mut!((*p).model).write(*model);
            addr_of_mut!((*p).ws).write(Workspace::new());
            addr_of_mut!((*p).lambda).write(jv(&gains.lambda));
            addr_of_mut!((*p).alpha).write(jv(&gains.alpha));
            addr_of_mut!((*p).beta).write(jv(&gains.beta));
            addr_of_mut!((*p).smc_gain).write(jv(&gains.smc_gain));
            addr_of_mut!((*p).gamma).write(T::c(gains.gamma));
            addr_of_mut!((*p).w_max).write(T::c(gains.w_max));
            addr_of_mut!((*p).v_clamp).write(T::c(gains.v_clamp));
            addr_of_mut!((*p).dt_max).write(T::c(gains.dt_max_s));
            addr_of_mut!((*p).torque_limits).write(jv(&gains.torque_limits_nm));
            addr_of_mut!((*p).q_max).write(jv(&gains.q_max_rad));
            addr_of_mut!((*p).qd_max).write(jv(&gains.qd_max_rad_s));
            addr_of_mut!((*p).active).write(false);
            // W (N x 6) and the two Phi buffers (2 x N), scalar by scalar: `Weights` is
            // repr(transparent) over [[T; 6]; N]; an SVector is nalgebra's repr(C) Matrix over
            // its repr(transparent) ArrayStorage [[T; N]; 1], so [SVector; 2] is 2 N scalars.
            let w = addr_of_mut!((*p).weights) as *mut T;
            for i in 0..N * NJ {
                w.add(i).write(T::zero());
            }
            let phi = addr_of_mut!((*p).phi) as *mut T;
            for i in 0..2 * N {
                phi.add(i).write(T::zero());
            }
            addr_of_mut!((*p).prev).write(0);
            addr_of_mut!((*p).phi_sq).write([T::zero(); 2]);
            addr_of_mut!((*p).f_prev).write(JointVec::zeros());
            addr_of_mut!((*p).nsq).write(T::zero());
            addr_of_mut!((*p).nsq_err).write(T::zero());
            let eps = T::default_epsilon();
            addr_of_mut!((*p).nsq_err_coef).write(T::c(N as f64 + 16.0) * eps);
            let w_max = T::c(gains.w_max);
            addr_of_mut!((*p).nsq_limit).write(w_max * w_max * (T::one() - T::c(8.0) * eps));
            addr_of_mut!((*p).v).write(JointVec::zeros());
            addr_of_mut!((*p).weight_norm).write(T::zero());
            addr_of_mut!((*p).s_prev).write(JointVec::zeros());
            addr_of_mut!((*p).t_prev).write(T::zero());
            addr_of_mut!((*p).have_prev).write(false);
        }
    }

    /// Which law this is.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }
    /// The estimated weights W (N x 6).
    pub fn weights(&self) -> &Weights<T, N> {
        &self.weights
    }
    /// The super-twisting integral state v.
    pub fn v(&self) -> &JointVec<T> {
        &self.v
    }
    /// The RBF network.
    pub fn rbf(&self) -> &RbfNetwork<T, N> {
        &self.rbf
    }

    fn safe(&self, flags_: u32, s: JointVec<T>, e: JointVec<T>) -> Torque<T> {
        Torque {
            tau: JointVec::zeros(),
            report: Report { s, e, weight_norm: self.weight_norm, saturated_mask: 0, flags: flags_ | flags::SAFE_TORQUE | flags::INTEGRATION_SKIPPED },
        }
    }

    /// This step's `W^T Phi(x)` (eq. 3), x = [q, qd]; when `gain_dt` is given, W is first
    /// advanced by the Euler step of eq. (8) with the previous step's Phi and s and projected
    /// back onto the ball, in one sweep over W with the output. Returns `(W^T Phi, projected)`.
    /// Real-time safe.
    ///
    /// ||W||_F^2 after the Euler step `W_k = W_{k-1} + a c^T` (a = Phi_{k-1}, c = gamma dt
    /// s_{k-1}) follows from the previous step's output `f_{k-1} = W_{k-1}^T a`:
    /// `||W_k||^2 = ||W_{k-1}||^2 + 2 c . f_{k-1} + ||a||^2 ||c||^2` (O(N) instead of a third
    /// multiply-add per weight). The recurrence carries a bound `err` on its distance from
    /// the exact ||W||_F^2 of the stored W, grown each step by `(N + 16) eps` times
    /// `(2 (nsq + err) + |pred| + 2 sum_k |c_k f_k| + 2 ||a||^2 ||c||^2)` (the rounding of
    /// f, of the stored update and of the recurrence itself, each below half of that). It is
    /// used only while `(pred + err) (1 + (N + 16) eps) <= W_max^2 (1 - 8 eps)`, which keeps
    /// the computed ||W||_F (`Weights::norm`) at or below W_max; otherwise the sweep also
    /// computes ||W||_F^2 exactly, the projection acts on that, and the recurrence restarts
    /// from it. A skipped integration leaves W and the recurrence as they are; the output
    /// is `W^T Phi` of the W and Phi kept, as the recurrence needs.
    #[inline]
    fn rbf_term(&mut self, q: &JointVec<T>, qd: &JointVec<T>, gain_dt: Option<T>) -> (JointVec<T>, bool) {
        let (prev, cur) = match &mut self.phi {
            [a, b] if self.prev == 0 => (&*a, b),
            [a, b] => (&*b, a),
        };
        let cur_sq = self.rbf.activations_into(q, qd, cur);
        let mut projected = false;
        let f_hat = match gain_dt {
            Some(g) => {
                let (mut cf, mut cf_abs, mut cc) = (T::zero(), T::zero(), T::zero());
                for k in 0..NJ {
                    let ck = g * self.s_prev[k];
                    let p = ck * self.f_prev[k];
                    cf += p;
                    cf_abs += p.abs();
                    cc += ck * ck;
                }
                let ac = self.phi_sq[self.prev] * cc;
                let pred = (self.nsq + (cf + cf)) + ac;
                let hi = self.nsq + self.nsq_err;
                let err = self.nsq_err + self.nsq_err_coef * (((hi + hi) + pred.abs()) + ((cf_abs + cf_abs) + (ac + ac)));
                if (pred + err) * (T::one() + self.nsq_err_coef) <= self.nsq_limit {
                    // Inside the ball with margin: W += dt Gamma Phi s^T needs no projection.
                    self.nsq = pred;
                    self.nsq_err = err;
                    self.weight_norm = pred.sqrt_();
                    self.weights.adapt_and_output_only(prev, &self.s_prev, g, cur)
                } else {
                    // W += dt Gamma Phi s^T, then back onto the ball (the discrete eq. 8).
                    let (f_hat, nsq) = self.weights.adapt_and_output(prev, &self.s_prev, g, cur);
                    let (p, n, nsq, out) = crate::rbf::project_weights_and_output(&mut self.weights, nsq, self.w_max, cur);
                    self.weight_norm = n;
                    self.nsq = nsq;
                    self.nsq_err = self.nsq_err_coef * nsq;
                    projected = p;
                    out.unwrap_or(f_hat)
                }
            }
            None => self.weights.output(cur),
        };
        self.phi_sq[self.prev ^ 1] = cur_sq;
        self.f_prev = f_hat;
        self.prev ^= 1;
        (f_hat, projected)
    }
}

impl<T: Real, const N: usize> JointController<T> for SlidingModeController<T, N> {
    fn activate(&mut self, t: T, _state: &State<T>) {
        self.active = true;
        self.weights.set_zero();
        self.weight_norm = T::zero();
        self.phi_sq = [T::zero(); 2];
        self.f_prev = JointVec::zeros();
        self.nsq = T::zero();
        self.nsq_err = T::zero();
        self.v = JointVec::zeros();
        for p in self.phi.iter_mut() {
            p.fill(T::zero());
        }
        self.s_prev = JointVec::zeros();
        self.t_prev = t;
        self.have_prev = false;
    }

    fn step(&mut self, t: T, state: &State<T>, r: &Reference<T>) -> Torque<T> {
        let z = JointVec::zeros();
        if !self.active {
            return self.safe(flags::INACTIVE, z, z);
        }
        // Input checks: a defined safe output for any bad input.
        let finite = |v: &JointVec<T>| v.iter().all(|x| x.finite());
        if !finite(&state.q) || !finite(&state.qd) {
            self.have_prev = false;
            return self.safe(flags::FAULT_NONFINITE_STATE, z, z);
        }
        if (0..NJ).any(|i| state.q[i].abs() > self.q_max[i] || state.qd[i].abs() > self.qd_max[i]) {
            self.have_prev = false;
            return self.safe(flags::FAULT_OUT_OF_RANGE, z, z);
        }
        if !finite(&r.q) || !finite(&r.qd) || !finite(&r.qdd) {
            self.have_prev = false;
            return self.safe(flags::FAULT_NONFINITE_REFERENCE, z, z);
        }
        let mut out_flags = 0;
        // Advance the integrators over [t_prev, t] (explicit Euler with the previous s, Phi).
        let dt = t - self.t_prev;
        let integrate = self.have_prev && t.finite() && dt > T::zero() && dt <= self.dt_max;
        if !integrate {
            out_flags |= flags::INTEGRATION_SKIPPED;
        }
        if t.finite() {
            self.t_prev = t;
        }
        if integrate && self.kind.uses_super_twisting() {
            super_twisting_integral(&mut self.v, &self.beta, &self.s_prev, dt, self.v_clamp);
        }

        // eq. (4)
        let (s, e, ed) = sliding_surface(&self.lambda, state, r);
        // Robust term entering as M0 u.
        let u = match self.kind {
            ControllerKind::RbfStsmc | ControllerKind::Stsmc => super_twisting(&self.alpha, &s, &self.v),
            ControllerKind::Smc => JointVec::from_fn(|i, _| -self.smc_gain[i] * sign(s[i])),
            ControllerKind::Rbf => JointVec::zeros(),
        };
        // RBF term W^T Phi(x), x = [q, qd], with W advanced by eq. (8) first.
        let f_hat = if self.kind.uses_rbf() {
            let (f_hat, projected) = self.rbf_term(&state.q, &state.qd, if integrate { Some(self.gamma * dt) } else { None });
            if projected {
                out_flags |= flags::PROJECTED;
            }
            f_hat
        } else {
            JointVec::zeros()
        };
        // eq. (6): tau = M0 (qdd_d - Lambda ed + u) + C0 qd + G0 - W^T Phi, the nominal part as
        // one inverse-dynamics pass: M0 a + C0 qd + G0 = RNEA(q, qd, a) (armature included).
        let acc = r.qdd - self.lambda.component_mul(&ed) + u;
        let tau_raw = dynamics::rnea(&self.model, &mut self.ws, &state.q, &state.qd, &acc) - f_hat;

        self.s_prev = s;
        self.have_prev = true;

        if !finite(&tau_raw) {
            self.have_prev = false;
            return self.safe(flags::FAULT_NONFINITE_TORQUE, s, e);
        }
        let mut mask = 0u8;
        let tau = JointVec::from_fn(|i, _| {
            let l = self.torque_limits[i];
            if tau_raw[i] > l || tau_raw[i] < -l {
                mask |= 1 << i;
            }
            clamp(tau_raw[i], l)
        });
        if mask != 0 {
            out_flags |= flags::SATURATED;
        }
        Torque { tau, report: Report { s, e, weight_norm: self.weight_norm, saturated_mask: mask, flags: out_flags } }
    }

    fn deactivate(&mut self) -> Torque<T> {
        self.active = false;
        self.have_prev = false;
        let z = JointVec::zeros();
        self.safe(flags::INACTIVE, z, z)
    }
}
