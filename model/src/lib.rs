//! Pure math of quadtwin, the digital twin of the leader-follower quadrotor formation of
//! Hou & Fantoni ("Interactive leader-follower consensus of multiple quadrotors based on
//! composite nonlinear feedback control").
//!
//! No IO, no async, no logging: the twin and the simulator call the same functions.
//!
//! - [`graph`]: formation graph, interaction matrix G (eq. 1), Ḡ, λmin, Corollary 1.
//! - [`formation`]: tracking error (eq. 2) and formation error (eq. 5).
//! - [`control`]: CNF controller (eqs. 15, 16, 23) and the Table I presets.
//! - [`feedforward`]: sources of Ẍ^d (zero, neighbours' broadcast commands, eq. 17 jointly).
//! - [`altitude`]: eqs. (9)–(11).
//! - [`attitude`]: desired attitude (eq. 12), attitude controller (eqs. 7–8), Euler kinematics.
//! - [`dynamics`]: rigid-body quadrotor with motor lag, drag and disturbances.
//! - [`mixer`]: thrust and torque → rotor thrusts, clamped at the rotors' limit.
//! - [`integrate`]: the fixed-step RK4 integrator.
//! - [`reference`]: r(t) with analytic derivatives; [`reference_config`]: the `[reference]`
//!   section (kinds, trajectory files, segments, start).
//! - [`estimator`]: velocity from mocap positions.
//! - [`outer_loops`]: the drones' outer loops, shared by the simulator and the twin.
//! - [`pose`]: [`MeasuredPose`], the one measured-pose type of the twin, ingest and simulator.
//! - [`mocap`], [`faults`], [`scenario`], [`sim`]: the flight simulator.
//! - [`paper`]: the Section IV-A comparison of Table I.
//! - [`config_bounds`]: the documented range of each physical config key.
//! - [`alignment`]: when a reference started, from the leaders' measured positions.
//!
//! ```
//! use quadtwin_model::{control::AxisController, graph::FormationGraph};
//! let graph = FormationGraph::paper_ring();
//! assert!(graph.lambda_min() > 0.0); // every connected sub-group has a leader
//! let u = AxisController::paper_circle().feedback(0.1, 0.0);
//! assert!(u < 0.0 && u.abs() <= 6.0); // bounded by 2M (Proposition 4)
//! ```

pub mod alignment;
pub mod altitude;
pub mod attitude;
pub mod config_bounds;
pub mod control;
pub mod dynamics;
pub mod error;
pub mod estimator;
pub mod faults;
pub mod feedforward;
pub mod formation;
pub mod graph;
pub mod integrate;
pub mod mixer;
pub mod mocap;
pub mod outer_loops;
pub mod paper;
pub mod per_drone;
pub mod pose;
pub mod reference;
pub mod reference_config;
pub mod scenario;
pub mod sim;

pub use error::ModelError;
pub use pose::MeasuredPose;
