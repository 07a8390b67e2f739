//! Benchmarks of the model crate (divan): the per-step cost of a lockstep twin, and whole
//! simulations.
//!
//! Run: `cargo bench -p quadtwin-model`. Counters make divan print throughputs that read
//! directly:
//! - `twin_step_4_drones`: one item = one drone-step, so 1/throughput is the time per drone
//!   per step (goal ≤ 1 µs);
//! - `sim_*`: one item = 1 ms of simulated flight, so the throughput in Kitem/s is the
//!   real-time factor (simulated seconds per wall second; goal ≥ 1000 for 4 drones);
//! - `rigid_body_step_1_drone`: the RK4 physics step alone, for comparison.

// Benchmark set-up: unwrap on fixed, valid inputs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use divan::counter::ItemsCount;
use divan::{Bencher, black_box};
use nalgebra::{Matrix3, Vector2, Vector3};
use quadtwin_model::altitude::{AltitudeController, thrust_with_tilt};
use quadtwin_model::attitude::{
    AttitudeGains, DesiredAttitudeFilter, EulerTrig, desired_attitude, torque_with, virtual_input,
};
use quadtwin_model::control::AxisController;
use quadtwin_model::dynamics::{BodyState, PlantEffects, VehicleParams, Wrench, step_with_inverse};
use quadtwin_model::feedforward::{FeedForward, LowPass, neighbour_command_mean};
use quadtwin_model::formation::{PlanarState, formation_error};
use quadtwin_model::graph::FormationGraph;
use quadtwin_model::reference::Reference;
use quadtwin_model::scenario::{DroneSpec, Scenario, ScenarioConfig};
use quadtwin_model::sim::Simulation;

/// The paper's circle: the formation file with the default simulator settings (30 s, 1 kHz,
/// seed 1, mocap 240 Hz), which are exactly those of data/scenarios/paper-circle.toml.
const PAPER_CIRCLE: &str = include_str!("../../data/formation/paper-circle.toml");

fn main() {
    divan::main();
}

fn paper_circle() -> Scenario {
    // The file's `[twin]` section is the twin's (its reading of recordings), not the model's.
    ScenarioConfig::from_toml_without(PAPER_CIRCLE, &["twin"])
        .unwrap()
        .validate()
        .unwrap()
}

/// A lockstep twin of n drones: every drone's outer and inner loops from the given states, then
/// one physics step, all at 1 kHz (the simulator runs the outer loops at the mocap rate instead).
struct LockstepTwin {
    graph: FormationGraph,
    offsets_m: Vec<Vector2<f64>>,
    reference: Reference,
    controller: AxisController,
    attitude: AttitudeGains,
    altitude: AltitudeController,
    vehicle: VehicleParams,
    inertia_inverse: Matrix3<f64>,
    plant: PlantEffects,
    dt_s: f64,
    t_s: f64,
    bodies: Vec<BodyState>,
    /// u_j broadcast at the previous step.
    commands: Vec<Vector2<f64>>,
    next_commands: Vec<Vector2<f64>>,
    feed_forward_lowpass: Vec<[LowPass; 2]>,
    attitude_filters: Vec<DesiredAttitudeFilter>,
    /// Scratch: the planar states the formation errors read.
    planar: Vec<PlanarState>,
}

impl LockstepTwin {
    fn new(scenario: &Scenario) -> Self {
        let n = scenario.drones.len();
        let dt_s = 1.0 / scenario.physics_rate_hz;
        let cutoff_hz = match scenario.feed_forward {
            FeedForward::NeighbourCommands {
                lowpass_cutoff_hz: Some(f),
            } => f,
            _ => 10.0,
        };
        Self {
            graph: scenario.graph.clone(),
            offsets_m: scenario.drones.iter().map(|d| d.offset_m).collect(),
            reference: scenario.reference.clone(),
            controller: scenario.controller,
            attitude: scenario.attitude,
            altitude: scenario.altitude,
            vehicle: scenario.vehicle,
            inertia_inverse: scenario.vehicle.inertia_inverse(),
            plant: scenario.plant,
            dt_s,
            t_s: 0.0,
            bodies: scenario
                .drones
                .iter()
                .map(|d| BodyState::hovering(d.initial_position_m, &scenario.vehicle))
                .collect(),
            commands: vec![Vector2::zeros(); n],
            next_commands: vec![Vector2::zeros(); n],
            feed_forward_lowpass: vec![[LowPass::new(cutoff_hz, dt_s); 2]; n],
            attitude_filters: vec![DesiredAttitudeFilter::new(scenario.desired_derivatives); n],
            planar: vec![PlanarState::default(); n],
        }
    }

    /// One twin step for every drone: formation error (eq. 5), CNF feedback per axis (eqs. 15,
    /// 23), neighbour-command feed-forward (eq. 17 per drone, low-passed), desired attitude
    /// (eq. 12), altitude command (eq. 10), attitude loop (eqs. 7–8), thrust (eq. 9), RK4 step.
    fn step(&mut self) {
        let reference = self.reference.sample(self.t_s);
        for (p, b) in self.planar.iter_mut().zip(&self.bodies) {
            *p = PlanarState {
                position_m: b.position_m.xy(),
                velocity_m_s: b.velocity_m_s.xy(),
            };
        }
        let g = self.vehicle.gravity_m_s2;
        for i in 0..self.bodies.len() {
            let e = formation_error(&self.graph, i, &self.planar, &self.offsets_m, &reference);
            let feedback = Vector2::new(
                self.controller.feedback(e.position_m.x, e.velocity_m_s.x),
                self.controller.feedback(e.position_m.y, e.velocity_m_s.y),
            );
            let mean = neighbour_command_mean(
                &self.graph,
                i,
                &self.commands,
                &reference.acceleration_m_s2,
            );
            let lowpass = &mut self.feed_forward_lowpass[i];
            let feed_forward = Vector2::new(lowpass[0].update(mean.x), lowpass[1].update(mean.y));
            let u = feedback + feed_forward;
            self.next_commands[i] = u;

            let body = self.bodies[i];
            let u_z = self
                .altitude
                .command(body.position_m.z, body.velocity_m_s.z);
            let trig = EulerTrig::from_attitude(&body.world_from_body);
            let rpy_rate = trig.euler_rate(&body.rate_in_body_rad_s);
            let desired = self.attitude_filters[i].update(&desired_attitude(&u, g), self.dt_s);
            let tau_bar = virtual_input(&self.attitude, &trig.rpy, &rpy_rate, &desired);
            let wrench = Wrench {
                thrust_command_n: thrust_with_tilt(self.vehicle.mass_kg, g, u_z, trig.tilt_cos()),
                torque_command_in_body_nm: torque_with(
                    &self.vehicle.inertia_kg_m2,
                    &trig,
                    &rpy_rate,
                    &tau_bar,
                ),
                ..Wrench::default()
            };
            self.bodies[i] = step_with_inverse(
                &body,
                &self.vehicle,
                &self.inertia_inverse,
                &self.plant,
                &wrench,
                self.dt_s,
            );
        }
        std::mem::swap(&mut self.commands, &mut self.next_commands);
        self.t_s += self.dt_s;
    }
}

/// Time per lockstep twin step of the paper's 4 drones; items are drone-steps.
///
/// The state keeps evolving across iterations (the formation flies the circle), as in a twin.
#[divan::bench]
fn twin_step_4_drones(bencher: Bencher) {
    let mut twin = LockstepTwin::new(&paper_circle());
    // Start in cruise, where every term of the controllers is active.
    for _ in 0..12_000 {
        twin.step();
    }
    bencher.counter(ItemsCount::new(4usize)).bench_local(|| {
        twin.step();
        black_box(&twin.bodies);
    });
}

/// The rigid-body part alone: one RK4 step (`dynamics::step_with_inverse`, 20 ms motor lag) of
/// one drone in a tilted turn. Read against `twin_step_4_drones` to see what the controllers
/// cost on top of the physics.
#[divan::bench]
fn rigid_body_step_1_drone(bencher: Bencher) {
    let scenario = paper_circle();
    let vehicle = scenario.vehicle;
    let inertia_inverse = vehicle.inertia_inverse();
    let mut body = BodyState::hovering(Vector3::new(2.0, 0.0, 1.0), &vehicle);
    body.world_from_body = quadtwin_model::attitude::from_euler_zyx(&Vector3::new(0.3, -0.2, 0.1));
    body.rate_in_body_rad_s = Vector3::new(0.5, -0.3, 0.1);
    body.velocity_m_s = Vector3::new(1.0, 2.0, 0.0);
    let wrench = Wrench {
        thrust_command_n: 4.6,
        torque_command_in_body_nm: Vector3::new(1e-3, -2e-3, 5e-4),
        ..Wrench::default()
    };
    bencher.bench_local(|| {
        step_with_inverse(
            black_box(&body),
            &vehicle,
            &inertia_inverse,
            &scenario.plant,
            &wrench,
            1e-3,
        )
    });
}

/// Runs `scenario` to its end; returns the simulation so that its drop is not timed.
fn run(bencher: Bencher, scenario: &Scenario) {
    let simulated_ms = (scenario.duration_s * 1000.0).round() as u64;
    bencher
        .counter(ItemsCount::new(simulated_ms))
        .with_inputs(|| Simulation::new(scenario.clone()).unwrap())
        .bench_local_values(|mut sim| {
            while let Some(frame) = sim.next_frame() {
                black_box(frame);
            }
            sim
        });
}

/// The first simulated second of paper-circle (4 drones, 1 kHz physics, 240 Hz mocap with
/// noise); items are simulated milliseconds. (The cost per step does not depend on the state:
/// there is no branch on it but the saturations.)
#[divan::bench(sample_count = 30)]
fn sim_4_drones_1khz(bencher: Bencher) {
    let mut scenario = paper_circle();
    scenario.duration_s = 1.0;
    run(bencher, &scenario);
}

/// 100 drones: a 10 × 10 grid formation (0.5 m spacing) with the 4-neighbour grid graph, the
/// first drone of each row a leader (one leader per 10), on the paper's circle.
fn hundred_drones() -> Scenario {
    let mut scenario = paper_circle();
    let side = 10;
    let spacing_m = 0.5;
    let r0 = scenario.reference.sample(0.0).position_m;
    let altitude_m = scenario.altitude.target_m;
    scenario.drones = (0..side * side)
        .map(|k| {
            let (row, col) = (k / side, k % side);
            let offset_m = Vector2::new(
                (col as f64 - 4.5) * spacing_m,
                (row as f64 - 4.5) * spacing_m,
            );
            DroneSpec {
                name: format!("uav{k:03}"),
                offset_m,
                initial_position_m: Vector3::new(r0.x + offset_m.x, r0.y + offset_m.y, altitude_m),
            }
        })
        .collect();
    let mut edges = Vec::new();
    for row in 0..side {
        for col in 0..side {
            let k = row * side + col;
            if col + 1 < side {
                edges.push((k, k + 1));
            }
            if row + 1 < side {
                edges.push((k, k + side));
            }
        }
    }
    let leaders: Vec<usize> = (0..side).map(|row| row * side).collect();
    scenario.graph = FormationGraph::new(side * side, &edges, &leaders).unwrap();
    scenario.graph.check_invertible().unwrap();
    scenario.duration_s = 1.0;
    scenario
}

/// One simulated second of 100 drones (see [`hundred_drones`]); items are simulated ms.
#[divan::bench(sample_count = 10)]
fn sim_100_drones_1khz(bencher: Bencher) {
    run(bencher, &hundred_drones());
}
