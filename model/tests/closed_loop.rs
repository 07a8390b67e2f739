//! Closed-loop tests: the attitude controller (eqs. 7–8) against the rigid body, and whole
//! flights of the simulator (hover, determinism digest, the paper's circle, the feed-forward).
//!
//! The flights are simulations of up to 30 s; the default circle flight is flown once and shared
//! by the tests that read it.
//!
//! Run: `cargo test -p quadtwin-model --test closed_loop -- --nocapture` prints the measured
//! numbers. Measured (paper-circle, seed 1, after 12 s):
//!
//! ```text
//! feed-forward                      max tilt [°]       RMS |e_i| [m]           RMS ΔΘ^d_pitch/frame [rad]
//! neighbour commands, 10 Hz (file)  21.3 21.8 22.0 21.8  0.020 0.020 0.021 0.020  0.0120 0.0137 0.0138 0.0135
//! neighbour commands, unfiltered                         0.013 0.004 0.004 0.004  0.0273 0.0363 0.0391 0.0360
//! zero                                                   0.178 0.229 0.315 0.229
//! ```

// Test code: unwrap on values the test itself constructed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use quadtwin_model::attitude::{euler_zyx, from_euler_zyx, torque, wrap_angle};
use quadtwin_model::dynamics::{
    BodyState, PlantEffects, VehicleParams, Wrench, angular_acceleration, step,
};
use quadtwin_model::feedforward::FeedForward;
use quadtwin_model::reference::Reference;
use quadtwin_model::scenario::{Scenario, ScenarioConfig};
use quadtwin_model::sim::{SimFrame, Simulation};
use sha2::{Digest, Sha256};

/// The paper's circle: the formation file with the default simulator settings (30 s, 1 kHz,
/// seed 1, mocap 240 Hz), which are exactly those of data/scenarios/paper-circle.toml.
const PAPER_CIRCLE: &str = include_str!("../../data/formation/paper-circle.toml");

fn paper_circle() -> Scenario {
    // The file's `[twin]` section is the twin's (its reading of recordings), not the model's.
    ScenarioConfig::from_toml_without(PAPER_CIRCLE, &["twin"])
        .unwrap()
        .validate()
        .unwrap()
}

fn fly(scenario: Scenario) -> Vec<SimFrame> {
    let mut sim = Simulation::new(scenario).unwrap();
    std::iter::from_fn(|| sim.next_frame()).collect()
}

/// Proptest's defaults (`PROPTEST_CASES` applies), with failing cases saved next to this file
/// (`*.proptest-regressions`, to be committed) — the default lookup wants a lib.rs or main.rs.
fn config() -> ProptestConfig {
    ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Eqs. (7)–(8): the attitude controller linearizes the rotational dynamics to Θ̈ = τ̄
// ---------------------------------------------------------------------------------------------

/// T of eq. (7) written out again here (ω = T Θ̇ for ZYX angles), and its time derivative.
fn t_and_t_dot(rpy: &Vector3<f64>, rate: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let (sp, cp) = rpy.x.sin_cos();
    let (st, ct) = rpy.y.sin_cos();
    let (dp, dt) = (rate.x, rate.y);
    let t = Matrix3::new(1.0, 0.0, -st, 0.0, cp, ct * sp, 0.0, -sp, ct * cp);
    #[rustfmt::skip]
    let t_dot = Matrix3::new(
        0.0, 0.0, -ct * dt,
        0.0, -sp * dp, -st * dt * sp + ct * cp * dp,
        0.0, -cp * dp, -st * dt * cp - ct * sp * dp,
    );
    (t, t_dot)
}

/// Θ̈ of the rigid body under `torque_nm`, analytically: ω = TΘ̇ gives ω̇ = ṪΘ̇ + TΘ̈, with ω̇
/// from `dynamics::angular_acceleration`.
fn euler_acceleration_analytic(
    inertia: &Matrix3<f64>,
    rpy: &Vector3<f64>,
    rate: &Vector3<f64>,
    torque_nm: &Vector3<f64>,
) -> Vector3<f64> {
    let (t, t_dot) = t_and_t_dot(rpy, rate);
    let omega = t * rate;
    let omega_dot = angular_acceleration(inertia, &omega, torque_nm);
    t.try_inverse().unwrap() * (omega_dot - t_dot * rate)
}

/// Θ̈ of the rigid body under `torque_nm`, numerically: integrate the full body (quaternion
/// attitude, no motor lag) ±h with `dynamics::step` and take the second central difference of
/// the ZYX angles. Independent of T and of eq. (7)'s algebra.
fn euler_acceleration_integrated(
    vehicle: &VehicleParams,
    rpy: &Vector3<f64>,
    rate: &Vector3<f64>,
    torque_nm: &Vector3<f64>,
    h_s: f64,
) -> Vector3<f64> {
    let (t, _) = t_and_t_dot(rpy, rate);
    let mut body = BodyState::hovering(Vector3::zeros(), vehicle);
    body.world_from_body = from_euler_zyx(rpy);
    body.rate_in_body_rad_s = t * rate;
    let wrench = Wrench {
        torque_command_in_body_nm: *torque_nm,
        ..Wrench::default()
    };
    let plant = PlantEffects::default();
    let at = |dt: f64| euler_zyx(&step(&body, vehicle, &plant, &wrench, dt).world_from_body);
    let (now, ahead, behind) = (euler_zyx(&body.world_from_body), at(h_s), at(-h_s));
    Vector3::from_fn(|k, _| {
        (wrap_angle(ahead[k] - now[k]) + wrap_angle(behind[k] - now[k])) / (h_s * h_s)
    })
}

fn vehicle_with_inertia(inertia: Matrix3<f64>) -> VehicleParams {
    VehicleParams {
        inertia_kg_m2: inertia,
        ..paper_circle().vehicle
    }
}

/// A symmetric positive-definite inertia: principal moments in [1e-3, 1e-2] kg·m² about
/// randomly rotated principal axes (so eq. 7 is exercised with products of inertia too).
fn arb_inertia() -> impl Strategy<Value = Matrix3<f64>> {
    let moment = 1e-3f64..1e-2;
    let angle = -3.0f64..3.0;
    (
        moment.clone(),
        moment.clone(),
        moment,
        angle.clone(),
        angle.clone(),
        angle,
    )
        .prop_map(|(a, b, c, r, p, y)| {
            let axes = UnitQuaternion::from_euler_angles(r, p, y)
                .to_rotation_matrix()
                .into_inner();
            axes * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * axes.transpose()
        })
}

fn arb_vec3(range: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn arb_attitude() -> impl Strategy<Value = Vector3<f64>> {
    let tilt = 60f64.to_radians();
    (-tilt..tilt, -tilt..tilt, -3.1f64..3.1).prop_map(|(r, p, y)| Vector3::new(r, p, y))
}

const FD_STEP_S: f64 = 2e-4;

proptest! {
    #![proptest_config(config())]

    /// Eq. (7) with the true inertia makes the rotational dynamics Θ̈ = τ̄ (eq. 8's virtual
    /// input), for |φ|, |θ| < 60°, any Euler rates and τ̄: checked analytically and through the
    /// integrated rigid body. Tolerances relative to 1 + |τ̄| + |Θ̇|²: 1e-11 analytic (measured
    /// 3e-15), 1e-4 for the ±0.2 ms finite difference (measured 4e-6 over 20 000 cases).
    #[test]
    fn attitude_controller_makes_euler_acceleration_equal_virtual_input(
        inertia in prop_oneof![Just(paper_circle().vehicle.inertia_kg_m2), arb_inertia()],
        rpy in arb_attitude(),
        rate in arb_vec3(3.0),
        tau_bar in arb_vec3(50.0),
    ) {
        let tau = torque(&inertia, &rpy, &rate, &tau_bar);
        let scale = 1.0 + tau_bar.norm() + rate.norm_squared();
        let analytic = euler_acceleration_analytic(&inertia, &rpy, &rate, &tau);
        prop_assert!((analytic - tau_bar).norm() < 1e-11 * scale, "Θ̈ {analytic} vs τ̄ {tau_bar}");
        let vehicle = vehicle_with_inertia(inertia);
        let integrated = euler_acceleration_integrated(&vehicle, &rpy, &rate, &tau, FD_STEP_S);
        prop_assert!((integrated - tau_bar).norm() < 1e-4 * scale, "Θ̈ {integrated} vs τ̄ {tau_bar}");
    }
}

/// Eq. (7) needs the vehicle's true J: computed with 1.5 J (the plant keeps J), Θ̈ misses τ̄ by
/// about half of it, far above both methods' error.
#[test]
fn attitude_controller_with_wrong_inertia_misses_virtual_input() {
    let vehicle = paper_circle().vehicle;
    let j = vehicle.inertia_kg_m2;
    let rpy = Vector3::new(0.3, -0.4, 0.5);
    let rate = Vector3::new(1.0, -2.0, 0.5);
    let tau_bar = Vector3::new(10.0, -5.0, 2.0);
    let right = torque(&j, &rpy, &rate, &tau_bar);
    let wrong = torque(&(j * 1.5), &rpy, &rate, &tau_bar);
    let miss_analytic = (euler_acceleration_analytic(&j, &rpy, &rate, &wrong) - tau_bar).norm();
    let miss_integrated =
        (euler_acceleration_integrated(&vehicle, &rpy, &rate, &wrong, FD_STEP_S) - tau_bar).norm();
    let hit_integrated =
        (euler_acceleration_integrated(&vehicle, &rpy, &rate, &right, FD_STEP_S) - tau_bar).norm();
    eprintln!(
        "|τ̄| = {:.3} rad/s²; |Θ̈ − τ̄| with 1.5 J: {miss_analytic:.4} (analytic), \
         {miss_integrated:.4} (integrated); with J: {hit_integrated:.2e} (integrated)",
        tau_bar.norm()
    );
    assert!(miss_analytic > 0.25 * tau_bar.norm());
    assert!(miss_integrated > 0.25 * tau_bar.norm());
    assert!(hit_integrated < 1e-3 * miss_integrated);
}

// ---------------------------------------------------------------------------------------------
// Whole flights
// ---------------------------------------------------------------------------------------------

/// The paper-circle drones at rest in their slots, the reference held there, and no mocap
/// noise: an exact equilibrium of the whole closed loop (formation, altitude, attitude, plant).
fn hover_scenario() -> Scenario {
    let mut scenario = paper_circle();
    scenario.reference = Reference::Fixed {
        point_m: scenario.reference.sample(0.0).position_m,
    };
    scenario.mocap.position_noise_m = 0.0;
    scenario.mocap.orientation_noise_rad = 0.0;
    scenario.mocap.latency_s = 0.0;
    scenario.duration_s = 10.0;
    scenario
}

/// Largest position (m) and attitude (rad) excursion from the start over a flight.
fn excursion(scenario: &Scenario, frames: &[SimFrame]) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for frame in frames {
        for (truth, drone) in frame.truth.iter().zip(&scenario.drones) {
            worst.0 = worst
                .0
                .max((truth.position_m - drone.initial_position_m).norm());
            worst.1 = worst.1.max(truth.attitude_rpy_rad.abs().max());
        }
    }
    worst
}

/// Hover is an equilibrium of the full closed loop: 10 s within 1e-6 m and 1e-6 rad of the
/// start. Mocap noise of the default 0.3 mm does move the drones out of that ball, so the
/// bound is not vacuous.
#[test]
fn hover_is_an_equilibrium_of_the_closed_loop() {
    let scenario = hover_scenario();
    let frames = fly(scenario.clone());
    assert!(frames.len() >= 2400, "{} frames", frames.len());
    let (position, attitude) = excursion(&scenario, &frames);
    eprintln!("hover, no noise: max excursion {position:.3e} m, {attitude:.3e} rad");
    assert!(
        position < 1e-6 && attitude < 1e-6,
        "{position} m, {attitude} rad"
    );

    let mut noisy = scenario;
    noisy.mocap = paper_circle().mocap;
    let frames = fly(noisy.clone());
    let (position, attitude) = excursion(&noisy, &frames);
    eprintln!("hover, default mocap noise: max excursion {position:.3e} m, {attitude:.3e} rad");
    assert!(position > 1e-5 && attitude > 1e-5);
}

/// SHA-256 of every mocap sample (position, quaternion) and every true position, in order, as
/// little-endian f64 bit patterns. A missing sample hashes as one 0xFF byte.
fn digest(frames: &[SimFrame]) -> String {
    let mut hasher = Sha256::new();
    let mut put = |x: f64| hasher.update(x.to_bits().to_le_bytes());
    for frame in frames {
        for sample in &frame.mocap.samples {
            match sample.pose {
                Some(pose) => {
                    pose.position_in_world_m.iter().for_each(|&x| put(x));
                    pose.world_from_body.coords.iter().for_each(|&x| put(x));
                }
                None => put(f64::from_bits(u64::MAX)),
            }
        }
        for truth in &frame.truth {
            truth.position_m.iter().for_each(|&x| put(x));
        }
    }
    format!("{:x}", hasher.finalize())
}

/// SHA-256 of the first 5 s of paper-circle (see [`digest`]), on x86_64 Linux. It pins the
/// model's arithmetic bit for bit: libm's transcendental functions may differ on another
/// platform, where a mismatch is not a regression.
const PAPER_CIRCLE_5S_DIGEST: &str =
    "e1f7bad4489c7a9db052b619410af5220e1766f1c9e3802ea583a851db4d7211";

/// Determinism (rapier's snapshot habit): the same scenario and seed give the same frames bit
/// for bit, run after run, and the same as when this constant was last recorded.
#[test]
fn paper_circle_golden_digest() {
    let mut scenario = paper_circle();
    scenario.duration_s = 5.0;
    let first = digest(&fly(scenario.clone()));
    let second = digest(&fly(scenario));
    assert_eq!(
        first, second,
        "two runs of the same scenario differ: the simulator is not deterministic"
    );
    assert!(
        first == PAPER_CIRCLE_5S_DIGEST,
        "the paper-circle digest changed:\n    recorded: {PAPER_CIRCLE_5S_DIGEST}\n    now:      {first}\n\
         If you changed the model's arithmetic on purpose (dynamics, controllers, integration \
         order, mocap noise), check the flight still does what it should (the other tests of \
         this file) and update PAPER_CIRCLE_5S_DIGEST in model/tests/closed_loop.rs to the new \
         value. If you did not mean to change the numbers, this is a regression."
    );
}

/// Per-drone statistics of a flight after `after_s` (once the circle is at cruise speed).
#[derive(Debug, Clone)]
struct FlightStats {
    /// max(|roll|, |pitch|), degrees.
    max_tilt_deg: Vec<f64>,
    /// max |e_i| (truth formation error), m.
    max_formation_error_m: Vec<f64>,
    /// RMS of |e_i|, m.
    rms_formation_error_m: Vec<f64>,
    /// RMS of the frame-to-frame change of the desired pitch, rad.
    rms_desired_pitch_step_rad: Vec<f64>,
}

fn stats(frames: &[SimFrame], after_s: f64) -> FlightStats {
    let n = frames[0].truth.len();
    let mut s = FlightStats {
        max_tilt_deg: vec![0.0; n],
        max_formation_error_m: vec![0.0; n],
        rms_formation_error_m: vec![0.0; n],
        rms_desired_pitch_step_rad: vec![0.0; n],
    };
    let mut count = 0usize;
    for pair in frames.windows(2) {
        let (previous, frame) = (&pair[0], &pair[1]);
        if frame.mocap.capture_time_s <= after_s {
            continue;
        }
        count += 1;
        for (i, truth) in frame.truth.iter().enumerate() {
            let rpy = truth.attitude_rpy_rad;
            s.max_tilt_deg[i] = s.max_tilt_deg[i].max(rpy.x.abs().max(rpy.y.abs()).to_degrees());
            let e = truth.formation_error_m.norm();
            s.max_formation_error_m[i] = s.max_formation_error_m[i].max(e);
            s.rms_formation_error_m[i] += e * e;
            let step = truth.desired_rpy_rad.y - previous.truth[i].desired_rpy_rad.y;
            s.rms_desired_pitch_step_rad[i] += step * step;
        }
    }
    for i in 0..n {
        s.rms_formation_error_m[i] = (s.rms_formation_error_m[i] / count as f64).sqrt();
        s.rms_desired_pitch_step_rad[i] = (s.rms_desired_pitch_step_rad[i] / count as f64).sqrt();
    }
    s
}

/// Cruise starts at start_s + ramp_s = 10 s; 12 s leaves 2 s for the transient.
const CRUISE_S: f64 = 12.0;

/// The default 30 s paper-circle flight, flown once for all tests of this binary.
fn circle_flight() -> &'static FlightStats {
    static FLIGHT: OnceLock<FlightStats> = OnceLock::new();
    FLIGHT.get_or_init(|| stats(&fly(paper_circle()), CRUISE_S))
}

fn sci(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", items.join(", "))
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Section IV-B.2, Fig. 14: on the 2 m circle at 2.7 m/s the drones tilt to about 20°
/// (centripetal 3.645 m/s², atan(0.3645) ≈ 20.0°, plus drag and the noise of the command),
/// and the formation holds: |e_i| stays under 5 cm at cruise.
#[test]
fn paper_circle_reaches_twenty_degrees_and_holds_the_formation() {
    let s = circle_flight();
    eprintln!("paper-circle after {CRUISE_S} s: {s:#.4?}");
    for i in 0..4 {
        assert!(
            (18.0..24.0).contains(&s.max_tilt_deg[i]),
            "drone {i}: max tilt {:.2}° outside [18°, 24°]",
            s.max_tilt_deg[i]
        );
        assert!(
            s.max_formation_error_m[i] < 0.05,
            "drone {i}: |e| up to {:.4} m",
            s.max_formation_error_m[i]
        );
    }
}

/// ERRATA 4: without the feed-forward Ẍ^d (the paper's aggregation setting), the followers
/// lag their slots on the circle: the formation error grows from centimetres to decimetres.
#[test]
fn circle_without_feed_forward_loses_the_formation() {
    let mut scenario = paper_circle();
    scenario.feed_forward = FeedForward::Zero;
    let zero = stats(&fly(scenario), CRUISE_S);
    let with = circle_flight();
    eprintln!(
        "RMS |e_i| after {CRUISE_S} s: feed-forward zero {:.4?} m, neighbour commands {:.4?} m",
        zero.rms_formation_error_m, with.rms_formation_error_m
    );
    assert!(
        mean(&zero.rms_formation_error_m) > 0.1,
        "{:?}",
        zero.rms_formation_error_m
    );
    assert!(mean(&zero.rms_formation_error_m) > 5.0 * mean(&with.rms_formation_error_m));
}

/// The neighbour-command feed-forward unfiltered (`lowpass_cutoff_hz: None`): the commands go
/// around the ring one round late, which amplifies mocap noise, and the desired pitch jumps
/// from frame to frame more than with the scenario's 10 Hz low-pass. (The low-pass costs
/// formation accuracy in exchange: the followers' |e_i| is about 4 mm unfiltered, 2 cm filtered.)
#[test]
fn unfiltered_neighbour_commands_make_the_desired_attitude_noisy() {
    let mut scenario = paper_circle();
    scenario.feed_forward = FeedForward::NeighbourCommands {
        lowpass_cutoff_hz: None,
    };
    let raw = stats(&fly(scenario), CRUISE_S);
    let filtered = circle_flight();
    eprintln!(
        "RMS frame-to-frame Δθ^d after {CRUISE_S} s: unfiltered {} rad, 10 Hz low-pass {} rad; \
         RMS |e_i| unfiltered {:.4?} m",
        sci(&raw.rms_desired_pitch_step_rad),
        sci(&filtered.rms_desired_pitch_step_rad),
        raw.rms_formation_error_m
    );
    // Measured ratios 2.3–2.9 per drone; the rest of the frame-to-frame change (about 0.013 rad
    // even filtered) is velocity-estimate noise through the CNF damping term k_N ė.
    for i in 0..4 {
        let (r, f) = (
            raw.rms_desired_pitch_step_rad[i],
            filtered.rms_desired_pitch_step_rad[i],
        );
        assert!(
            r > 1.5 * f,
            "drone {i}: unfiltered {r:.3e} vs filtered {f:.3e} rad"
        );
    }
    assert!(
        mean(&raw.rms_desired_pitch_step_rad) > 2.0 * mean(&filtered.rms_desired_pitch_step_rad)
    );
}

/// Guards the test helpers themselves: the formation error in the ground truth responds to a
/// displaced drone (so the flights above measure something).
#[test]
fn displaced_drone_shows_a_formation_error() {
    let mut scenario = hover_scenario();
    scenario.duration_s = 0.02;
    scenario.drones[2].initial_position_m += Vector3::new(0.1, 0.0, 0.0);
    let frames = fly(scenario);
    let e = frames[0].truth[2].formation_error_m;
    // UAV 3 is a follower with two neighbours: e = 0.1 m along x.
    assert!((e - Vector2::new(0.1, 0.0)).norm() < 1e-9, "{e}");
}

/// The twin's round without link patches is the simulator's round with a no-op patch, bit for
/// bit.
#[test]
fn round_as_broadcast_equals_a_round_with_a_no_op_patch() {
    use quadtwin_model::outer_loops::OuterLoops;
    let scenario = paper_circle();
    let mut patched = OuterLoops::new(&scenario).unwrap();
    let mut plain = OuterLoops::new(&scenario).unwrap();
    for k in 0..200 {
        let t = f64::from(k) / 240.0;
        for (i, d) in scenario.drones.iter().enumerate() {
            let wobble = Vector3::new((3.0 * t + i as f64).sin(), (2.0 * t).cos(), 0.01 * t);
            patched.measure(i, t, (d.initial_position_m + wobble).into());
            plain.measure(i, t, (d.initial_position_m + wobble).into());
        }
        let reference = scenario.reference.sample(t);
        patched.round_with_reference(t, &reference, &mut |_, _, _| {});
        plain.round_as_broadcast(t, &reference);
        for i in 0..scenario.drones.len() {
            assert_eq!(patched.output(i), plain.output(i));
        }
    }
}
