//! One drone's part of the twin's step: mocap judging (dropouts, tracking losses, glitches),
//! the attitude residual (measured − predicted, the prediction of eqs. 7–8), the deviation
//! detectors and the disturbance residual (eq. 9, [`super::disturbance`]).

use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
use quadtwin_model::attitude::{euler_zyx, wrap_angle};

use super::detect::{self, MissingRun, ThresholdDetector};
use super::disturbance::{
    DisturbanceEstimator, DisturbanceModel, DisturbanceSample, disturbance_update,
};
use super::{Axis, DroneFrame, Engine, MeasuredPose, MocapIssue, TwinEvent, TwinParams};

/// Per-drone bookkeeping of the engine.
#[derive(Debug, Clone)]
pub(super) struct DroneState {
    /// The last sample that was no glitch: (time, position).
    pub(super) last_accepted: Option<(f64, Point3<f64>)>,
    /// The last pose measured.
    pub(super) last_pose: Option<MeasuredPose>,
    /// The run of missing samples under way.
    pub(super) missing: Option<MissingRun>,
    /// The glitch under way: (start, last), s.
    pub(super) glitch: Option<(f64, f64)>,
    /// The deviation detectors, roll and pitch.
    pub(super) detectors: [ThresholdDetector; 2],
    /// The disturbance residual (eq. 9) and its detector.
    pub(super) disturbance: DisturbanceEstimator,
}

impl DroneState {
    /// Ends the deviation and disturbance detectors of drone `i` with `close` (the end of the
    /// flight, or a cut where judging stops), pushing the events that were under way.
    pub(super) fn close_detectors(
        &mut self,
        i: usize,
        events: &mut Vec<TwinEvent>,
        close: impl Fn(&mut ThresholdDetector) -> Option<detect::Span>,
    ) {
        for (axis_index, axis) in [Axis::Roll, Axis::Pitch].into_iter().enumerate() {
            if let Some(span) = close(&mut self.detectors[axis_index]) {
                events.push(deviation_event(i, axis, span));
            }
        }
        if let Some(span) = close(&mut self.disturbance.detector) {
            events.push(TwinEvent::Disturbance {
                drone: i,
                start_s: span.start_s,
                end_s: span.end_s,
                peak_force_n: self.disturbance.peak_force_n,
            });
        }
    }
}

impl Engine {
    /// Drone `i`'s part of the frame at `t`: its mocap sample judged, its model started at its
    /// first measurement, the residual against the model's prediction, the deviation detectors
    /// and the disturbance residual; the drone's frame (outer-loop outputs filled in later).
    pub(super) fn measure_drone(
        &mut self,
        i: usize,
        t: f64,
        pose: Option<MeasuredPose>,
        events: &mut Vec<TwinEvent>,
    ) -> DroneFrame {
        let Some(pose) = pose else {
            self.drones[i]
                .missing
                .get_or_insert(MissingRun {
                    start_s: t,
                    frames: 0,
                })
                .frames += 1;
            return self.held_frame(i);
        };
        let glitch = self.judge_mocap(i, t, &pose, events);
        if !self.primary.has_model(i) {
            self.primary
                .start_model(i, &self.model_params, pose.world_from_body);
        }
        let (measured_rpy, predicted_rpy, residual) = self.attitude_residual(i, &pose);
        let judged = self.judging.judgement(i).is_judged();
        self.detect_deviations(i, t, residual, judged, glitch, events);
        if !glitch {
            self.estimate_disturbance(i, t, &pose, &measured_rpy, judged, events);
        }
        self.drones[i].last_pose = Some(pose);
        self.drone_frame(i, pose, !glitch, measured_rpy, predicted_rpy, residual)
    }

    /// Mocap judging of drone `i`'s sample at `t`: a run of missing samples ends (a dropout
    /// of at least `dropout_min_frames`, or a tracking loss, which restarts the drone's model
    /// from this pose), and a jump no drone can make between accepted samples is a glitch.
    /// Whether this sample is a glitch.
    fn judge_mocap(
        &mut self,
        i: usize,
        t: f64,
        pose: &MeasuredPose,
        events: &mut Vec<TwinEvent>,
    ) -> bool {
        let params = &self.params;
        let d = &mut self.drones[i];
        if let Some(run) = d.missing.take() {
            let event = missing_event(i, run, t, params);
            let lost = matches!(
                event,
                TwinEvent::Mocap {
                    issue: MocapIssue::TrackingLoss,
                    ..
                }
            );
            if lost && self.primary.has_model(i) {
                self.primary
                    .start_model(i, &self.model_params, pose.world_from_body);
            }
            if run.frames >= params.dropout_min_frames || lost {
                events.push(event);
            }
        }
        let glitch = d.last_accepted.is_some_and(|(t0, p0)| {
            let jump = (pose.position_in_world_m - p0).norm();
            jump > params.glitch_min_jump_m && jump / (t - t0).max(1e-6) > params.glitch_speed_m_s
        });
        if glitch {
            let span = d.glitch.get_or_insert((t, t));
            span.1 = t;
        } else {
            if let Some(span) = d.glitch.take() {
                events.push(glitch_event(i, span));
            }
            d.last_accepted = Some((t, pose.position_in_world_m));
        }
        glitch
    }

    /// Drone `i`'s measured and predicted (roll, pitch, yaw) and the residual measured −
    /// predicted in (roll, pitch), wrapped, rad. The prediction is the attitude model's (eqs.
    /// 7–8 under the twin's set-points, eqs. 12 and 10); before the model has started, the
    /// measurement itself.
    fn attitude_residual(
        &self,
        i: usize,
        pose: &MeasuredPose,
    ) -> (Vector3<f64>, Vector3<f64>, Vector2<f64>) {
        let measured_rpy = euler_zyx(&pose.world_from_body);
        let predicted_rpy = self.primary.predicted_rpy_rad(i).unwrap_or(measured_rpy);
        let residual = Vector2::new(
            wrap_angle(measured_rpy.x - predicted_rpy.x),
            wrap_angle(measured_rpy.y - predicted_rpy.y),
        );
        (measured_rpy, predicted_rpy, residual)
    }

    /// The deviation detectors of drone `i` on its residual at `t`: reset while it is not
    /// judged, left alone on a glitch; a deviation that ended is pushed to `events`.
    fn detect_deviations(
        &mut self,
        i: usize,
        t: f64,
        residual: Vector2<f64>,
        judged: bool,
        glitch: bool,
        events: &mut Vec<TwinEvent>,
    ) {
        let d = &mut self.drones[i];
        if !judged {
            d.detectors.iter_mut().for_each(ThresholdDetector::reset);
        } else if !glitch {
            for (axis_index, axis) in [Axis::Roll, Axis::Pitch].into_iter().enumerate() {
                if let Some(span) = d.detectors[axis_index].update(t, residual[axis_index]) {
                    events.push(deviation_event(i, axis, span));
                }
            }
        }
    }

    /// The disturbance residual of drone `i` at `t` (eq. 9 with the altitude command u^Z of
    /// the last round, eq. 10); a disturbance that ended is pushed to `events`.
    fn estimate_disturbance(
        &mut self,
        i: usize,
        t: f64,
        pose: &MeasuredPose,
        measured_rpy_rad: &Vector3<f64>,
        judged: bool,
        events: &mut Vec<TwinEvent>,
    ) {
        let model = DisturbanceModel {
            scenario: &self.scenario,
            own: self.model_params.drone(i),
            params: &self.params,
        };
        let sample = DisturbanceSample {
            t_s: t,
            pose,
            measured_rpy_rad,
            u_z_m_s2: self.primary.output(i).u_z_m_s2,
            judged,
        };
        let d = &mut self.drones[i];
        if let Some(span) = disturbance_update(&mut d.disturbance, &model, &sample) {
            events.push(TwinEvent::Disturbance {
                drone: i,
                start_s: span.start_s,
                end_s: span.end_s,
                peak_force_n: d.disturbance.peak_force_n,
            });
        }
    }

    /// The frame of a drone without a measurement: its last pose, the model's prediction.
    pub(super) fn held_frame(&self, i: usize) -> DroneFrame {
        let d = &self.drones[i];
        let pose = d.last_pose.unwrap_or(MeasuredPose::new(
            self.scenario.drones[i].initial_position_m.into(),
            UnitQuaternion::identity(),
        ));
        let predicted = self
            .primary
            .predicted_rpy_rad(i)
            .unwrap_or_else(Vector3::zeros);
        let measured = euler_zyx(&pose.world_from_body);
        self.drone_frame(i, pose, false, measured, predicted, Vector2::zeros())
    }

    /// A drone's frame from its pose and prediction; the outer loops' outputs and the slot are
    /// filled in once the round has run.
    fn drone_frame(
        &self,
        i: usize,
        pose: MeasuredPose,
        measured: bool,
        measured_rpy_rad: Vector3<f64>,
        predicted_rpy_rad: Vector3<f64>,
        residual_rad: Vector2<f64>,
    ) -> DroneFrame {
        DroneFrame {
            measured,
            position_in_world_m: pose.position_in_world_m,
            world_from_body: pose.world_from_body,
            velocity_m_s: self.primary.outer().velocity_m_s(i),
            measured_rpy_rad,
            predicted_rpy_rad,
            desired_rpy_rad: Vector3::zeros(),
            residual_rad,
            formation_error_m: Vector2::zeros(),
            command_u_m_s2: Vector2::zeros(),
            slot_m: Vector3::zeros(),
            disturbance_force_n: self.drones[i].disturbance.force_n,
            disturbance_along_body_z_n: self.drones[i].disturbance.along_body_z_n,
            judgement: self.judging.judgement(i),
        }
    }
}

/// The mocap event of drone `drone`'s run of missing samples `run`, ended at `t`: a tracking
/// loss when it lasted `tracking_loss_s`, else a dropout.
pub(super) fn missing_event(
    drone: usize,
    run: MissingRun,
    t: f64,
    params: &TwinParams,
) -> TwinEvent {
    let issue = if t - run.start_s >= params.tracking_loss_s {
        MocapIssue::TrackingLoss
    } else {
        MocapIssue::Dropout
    };
    TwinEvent::Mocap {
        drone,
        issue,
        start_s: run.start_s,
        end_s: t,
    }
}

/// The deviation event of drone `drone`'s `axis` over `span`.
pub(super) fn deviation_event(drone: usize, axis: Axis, span: detect::Span) -> TwinEvent {
    TwinEvent::Deviation {
        drone,
        axis,
        start_s: span.start_s,
        end_s: span.end_s,
        peak_rad: span.peak,
    }
}

/// The glitch event of drone `drone` over (`start_s`, `end_s`).
pub(super) fn glitch_event(drone: usize, (start_s, end_s): (f64, f64)) -> TwinEvent {
    TwinEvent::Mocap {
        drone,
        issue: MocapIssue::Glitch,
        start_s,
        end_s,
    }
}
