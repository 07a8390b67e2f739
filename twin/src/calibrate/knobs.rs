//! The parameters `quadtwin calibrate` can identify, how each maps into the twin's model, and
//! the config key each is written to.
//!
//! The attitude loop of eq. 8 closes as Θ̈ = −(k2Θ/ε)(Θ̇ − Θ̇^d) − (k1Θ/ε²)(Θ − Θ^d) + Θ̈^d: only
//! the combinations k1Θ/ε² (ω_n²) and k2Θ/ε (2ζω_n) are identifiable, so those are fitted and ε
//! keeps its configured value. Positive quantities are fitted as logarithms (scale-free steps,
//! never negative); the latency as itself, clamped at 0. A drone whose loop differs from the
//! fleet's gets its own k1Θ/ε², k2Θ/ε ([`Knob::OwnStiffness`], [`Knob::OwnDamping`]), written
//! as `[drone.<name>.attitude]`, and/or its own motor lag ([`Knob::OwnMotorTimeConstant`]),
//! written as `[drone.<name>.vehicle] motor_time_constant_s`. Each drone's linear drag
//! ([`Knob::OwnLinearDrag`]) and thrust scale ([`Knob::OwnThrustScale`]) are fitted apart, from
//! the disturbance estimate (see `calibrate::translational`).

use quadtwin_model::attitude::DesiredDerivatives;
use quadtwin_model::config_bounds::THRUST_SCALE;
use quadtwin_model::feedforward::FeedForward;
use quadtwin_model::scenario::Scenario;

use crate::engine::TwinParams;

/// One identifiable parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Knob {
    /// k1Θ/ε² of an axis (0 roll, 1 pitch), 1/s² (eq. 8).
    StiffnessPerEpsilonSq(usize),
    /// k2Θ/ε of an axis, 1/s (eq. 8).
    DampingPerEpsilon(usize),
    /// First-order motor lag, s.
    MotorTimeConstant,
    /// Capture → drones acting, s.
    Latency,
    /// The g the firmware uses in eq. 12, m/s².
    Gravity,
    /// Cut-off of the velocity estimator, Hz.
    VelocityCutoff,
    /// Natural frequency of the Θ̇^d/Θ̈^d command filter, Hz.
    DerivativeCutoff,
    /// Cut-off of the feed-forward low-pass, Hz.
    FeedForwardCutoff,
    /// The yaw-to-roll inertia ratio J_zz/J_xx of the gyroscopic term ω×Jω (eq. 7).
    InertiaRatio,
    /// One drone's own k1Θ/ε² of an axis (drone index, axis), 1/s².
    OwnStiffness(usize, usize),
    /// One drone's own k2Θ/ε of an axis (drone index, axis), 1/s.
    OwnDamping(usize, usize),
    /// One drone's own first-order motor lag (drone index), s.
    OwnMotorTimeConstant(usize),
    /// One drone's own linear drag at its configured mass (drone index), N·s/m.
    OwnLinearDrag(usize),
    /// One drone's collective thrust per newton commanded (drone index).
    OwnThrustScale(usize),
}

const AXES: [&str; 2] = ["roll", "pitch"];

impl Knob {
    /// The knobs that apply to a model with these discrete options.
    pub fn applicable(scenario: &Scenario) -> Vec<Self> {
        let mut knobs = vec![
            Self::StiffnessPerEpsilonSq(0),
            Self::StiffnessPerEpsilonSq(1),
            Self::DampingPerEpsilon(0),
            Self::DampingPerEpsilon(1),
            Self::MotorTimeConstant,
            Self::Latency,
            Self::Gravity,
            Self::VelocityCutoff,
        ];
        if matches!(
            scenario.desired_derivatives,
            DesiredDerivatives::Filtered { .. }
        ) {
            knobs.push(Self::DerivativeCutoff);
        }
        if matches!(
            scenario.feed_forward,
            FeedForward::NeighbourCommands {
                lowpass_cutoff_hz: Some(_)
            }
        ) {
            knobs.push(Self::FeedForwardCutoff);
        }
        knobs
    }

    /// A readable name with its unit, e.g. `roll k1Θ/ε² [1/s²]` (a drone's own gain: without
    /// the drone).
    pub fn name(self) -> String {
        match self {
            Self::StiffnessPerEpsilonSq(a) => format!("{} k1Θ/ε² [1/s²]", AXES[a]),
            Self::DampingPerEpsilon(a) => format!("{} k2Θ/ε [1/s]", AXES[a]),
            Self::MotorTimeConstant => "motor time constant [s]".into(),
            Self::Latency => "latency capture → acting [s]".into(),
            Self::Gravity => "firmware g (eq. 12) [m/s²]".into(),
            Self::VelocityCutoff => "velocity estimator cut-off [Hz]".into(),
            Self::DerivativeCutoff => "Θ^d derivative filter [Hz]".into(),
            Self::FeedForwardCutoff => "feed-forward low-pass [Hz]".into(),
            Self::InertiaRatio => "inertia ratio J_zz/J_xx [-]".into(),
            Self::OwnStiffness(_, a) => format!("{} k1Θ/ε² [1/s²]", AXES[a]),
            Self::OwnDamping(_, a) => format!("{} k2Θ/ε [1/s]", AXES[a]),
            Self::OwnMotorTimeConstant(_) => "motor time constant [s]".into(),
            Self::OwnLinearDrag(_) => "linear drag [N·s/m]".into(),
            Self::OwnThrustScale(_) => "thrust scale [-]".into(),
        }
    }

    /// A short identifier for the JSON report, e.g. `roll_k1_per_eps2` (a drone's own gain: the
    /// same, the report names the drone).
    pub fn id(self) -> String {
        match self {
            Self::StiffnessPerEpsilonSq(a) => format!("{}_k1_per_eps2", AXES[a]),
            Self::DampingPerEpsilon(a) => format!("{}_k2_per_eps", AXES[a]),
            Self::MotorTimeConstant => "motor_time_constant_s".into(),
            Self::Latency => "latency_s".into(),
            Self::Gravity => "gravity_m_s2".into(),
            Self::VelocityCutoff => "velocity_cutoff_hz".into(),
            Self::DerivativeCutoff => "derivative_cutoff_hz".into(),
            Self::FeedForwardCutoff => "feed_forward_cutoff_hz".into(),
            Self::InertiaRatio => "inertia_ratio_zz_xx".into(),
            Self::OwnStiffness(_, a) => format!("{}_k1_per_eps2", AXES[a]),
            Self::OwnDamping(_, a) => format!("{}_k2_per_eps", AXES[a]),
            Self::OwnMotorTimeConstant(_) => "motor_time_constant_s".into(),
            Self::OwnLinearDrag(_) => "linear_drag_n_s_m".into(),
            Self::OwnThrustScale(_) => "thrust_scale".into(),
        }
    }

    /// The drone whose own gain this is (`None`: the fleet's).
    pub fn drone(self) -> Option<usize> {
        match self {
            Self::OwnStiffness(d, _)
            | Self::OwnDamping(d, _)
            | Self::OwnMotorTimeConstant(d)
            | Self::OwnLinearDrag(d)
            | Self::OwnThrustScale(d) => Some(d),
            _ => None,
        }
    }

    /// The same value of drone 0 for a drone's own knob (the same gain, lag or drag of every
    /// drone share it); `None` for the fleet's.
    pub fn kind(self) -> Option<Self> {
        match self {
            Self::OwnStiffness(_, a) => Some(Self::OwnStiffness(0, a)),
            Self::OwnDamping(_, a) => Some(Self::OwnDamping(0, a)),
            Self::OwnMotorTimeConstant(_) => Some(Self::OwnMotorTimeConstant(0)),
            Self::OwnLinearDrag(_) => Some(Self::OwnLinearDrag(0)),
            Self::OwnThrustScale(_) => Some(Self::OwnThrustScale(0)),
            _ => None,
        }
    }

    /// Whether the knob is fitted as its logarithm.
    pub fn logarithmic(self) -> bool {
        !matches!(
            self,
            Self::Latency | Self::Gravity | Self::OwnLinearDrag(_) | Self::OwnThrustScale(_)
        )
    }

    /// Its value in the model.
    pub fn value(self, scenario: &Scenario, params: &TwinParams) -> f64 {
        let eps = scenario.attitude.epsilon;
        match self {
            Self::StiffnessPerEpsilonSq(a) => scenario.attitude.k1[a] / (eps * eps),
            Self::DampingPerEpsilon(a) => scenario.attitude.k2[a] / eps,
            Self::MotorTimeConstant => scenario.plant.motor_time_constant_s,
            Self::Latency => params.latency_s,
            Self::Gravity => scenario.vehicle.gravity_m_s2,
            Self::VelocityCutoff => scenario.velocity_cutoff_hz,
            Self::DerivativeCutoff => match scenario.desired_derivatives {
                DesiredDerivatives::Filtered { cutoff_hz } => cutoff_hz,
                DesiredDerivatives::Zero => f64::NAN,
            },
            Self::FeedForwardCutoff => match scenario.feed_forward {
                FeedForward::NeighbourCommands {
                    lowpass_cutoff_hz: Some(hz),
                } => hz,
                _ => f64::NAN,
            },
            Self::InertiaRatio => {
                let j = &scenario.vehicle.inertia_kg_m2;
                j[(2, 2)] / j[(0, 0)]
            }
            Self::OwnStiffness(d, a) => scenario.drone_model(d).attitude.k1[a] / (eps * eps),
            Self::OwnDamping(d, a) => scenario.drone_model(d).attitude.k2[a] / eps,
            Self::OwnMotorTimeConstant(d) => scenario.drone_model(d).plant.motor_time_constant_s,
            Self::OwnLinearDrag(d) => scenario.drone_model(d).plant.linear_drag_n_s_m,
            Self::OwnThrustScale(d) => scenario.drone_model(d).plant.thrust_scale,
        }
    }

    /// The physically plausible range of its value around the config's `prior`: a candidate
    /// outside it is rejected by the fit (a model that far off can become unstable, and no
    /// firmware is that far from a lab's config).
    pub fn bounds(self, prior: f64) -> (f64, f64) {
        match self {
            Self::Latency => (0.0, 0.05),
            Self::Gravity => (9.0, 11.0),
            Self::MotorTimeConstant | Self::OwnMotorTimeConstant(_) => (0.002, 0.2),
            Self::OwnLinearDrag(_) => (0.0, f64::INFINITY),
            Self::OwnThrustScale(_) => (THRUST_SCALE.lo, THRUST_SCALE.hi),
            _ => (prior / 5.0, prior * 5.0),
        }
    }

    /// Sets its value in the model.
    pub fn set(self, scenario: &mut Scenario, params: &mut TwinParams, value: f64) {
        let eps = scenario.attitude.epsilon;
        match self {
            Self::StiffnessPerEpsilonSq(a) => scenario.attitude.k1[a] = value * eps * eps,
            Self::DampingPerEpsilon(a) => scenario.attitude.k2[a] = value * eps,
            Self::MotorTimeConstant => scenario.plant.motor_time_constant_s = value,
            Self::Latency => params.latency_s = value.max(0.0),
            Self::Gravity => scenario.vehicle.gravity_m_s2 = value,
            Self::VelocityCutoff => scenario.velocity_cutoff_hz = value,
            Self::DerivativeCutoff => {
                scenario.desired_derivatives = DesiredDerivatives::Filtered { cutoff_hz: value }
            }
            Self::FeedForwardCutoff => {
                scenario.feed_forward = FeedForward::NeighbourCommands {
                    lowpass_cutoff_hz: Some(value),
                }
            }
            Self::InertiaRatio => {
                let j = &mut scenario.vehicle.inertia_kg_m2;
                j[(2, 2)] = value * j[(0, 0)];
            }
            Self::OwnStiffness(d, a) => {
                let mut k1 = scenario.drone_model(d).attitude.k1;
                k1[a] = value * eps * eps;
                scenario.drones[d].overrides.k1 = Some(k1);
            }
            Self::OwnDamping(d, a) => {
                let mut k2 = scenario.drone_model(d).attitude.k2;
                k2[a] = value * eps;
                scenario.drones[d].overrides.k2 = Some(k2);
            }
            Self::OwnMotorTimeConstant(d) => {
                scenario.drones[d].overrides.motor_time_constant_s = Some(value)
            }
            Self::OwnLinearDrag(d) => {
                scenario.drones[d].overrides.linear_drag_n_s_m = Some(value.max(0.0))
            }
            Self::OwnThrustScale(d) => scenario.drones[d].overrides.thrust_scale = Some(value),
        }
    }

    /// The value the optimizer works on.
    pub fn to_internal(self, value: f64) -> f64 {
        if self.logarithmic() {
            value.ln()
        } else {
            value
        }
    }

    /// Back from the optimizer's value.
    pub fn from_internal(self, x: f64) -> f64 {
        if self.logarithmic() { x.exp() } else { x }
    }

    /// The finite-difference step on the internal value.
    pub fn step(self) -> f64 {
        match self {
            Self::Latency => 2e-4,
            Self::Gravity => 0.02,
            _ => 0.01,
        }
    }
}

/// Sets every knob of `knobs` from the internal vector `x`.
pub fn apply(knobs: &[Knob], x: &[f64], scenario: &mut Scenario, params: &mut TwinParams) {
    for (k, &xi) in knobs.iter().zip(x) {
        k.set(scenario, params, k.from_internal(xi));
    }
}
