//! Motion-capture emulation: rate, noise, latency, dropouts, single-frame glitches and
//! tracking loss, reproducible from a seed.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64Mcg;

use crate::pose::MeasuredPose;

/// Why a mocap sample is wrong or missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MocapEvent {
    /// A physically impossible one-frame jump (e.g. reflections; the paper's UAV 3 near 10 s).
    Glitch,
    /// A random missing sample.
    Dropout,
    /// The body is not tracked over an interval (occlusion).
    TrackingLoss,
}

impl MocapEvent {
    /// A short label, as recorded in ground truth.
    pub fn label(self) -> &'static str {
        match self {
            Self::Glitch => "glitch",
            Self::Dropout => "dropout",
            Self::TrackingLoss => "tracking-loss",
        }
    }
}

/// One body's sample in a frame: the pose, or none when it was not tracked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSample {
    /// The reported pose; `None` for a dropout or tracking loss.
    pub pose: Option<MeasuredPose>,
    /// What was done to this sample, if anything.
    pub event: Option<MocapEvent>,
}

/// A single-frame glitch: the first frame at or after `time_s` reports the drone offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Glitch {
    /// Drone index.
    pub drone: usize,
    /// Time of the glitch, s.
    pub time_s: f64,
    /// Offset added to the reported position, m.
    pub offset_m: Vector3<f64>,
}

/// An interval in which a drone is not tracked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLoss {
    /// Drone index.
    pub drone: usize,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
}

/// Settings of the emulated mocap system.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapSettings {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Standard deviation of the position noise per axis, m.
    pub position_noise_m: f64,
    /// Standard deviation of the orientation noise per axis (small rotation vector), rad.
    pub orientation_noise_rad: f64,
    /// Time from capture to delivery to the drones, s.
    pub latency_s: f64,
    /// Probability that a sample is missing, independently per drone and frame.
    pub dropout_probability: f64,
    /// Scheduled glitches.
    pub glitches: Vec<Glitch>,
    /// Scheduled tracking losses.
    pub tracking_losses: Vec<TrackingLoss>,
}

/// The emulator: turns true poses into what the mocap system reports.
#[derive(Debug, Clone)]
pub struct MocapEmulator {
    settings: MocapSettings,
    rng: Pcg64Mcg,
    glitch_done: Vec<bool>,
}

impl MocapEmulator {
    /// An emulator with `settings`, its noise drawn from `seed`.
    pub fn new(settings: MocapSettings, seed: u64) -> Self {
        let glitch_done = vec![false; settings.glitches.len()];
        Self {
            settings,
            rng: Pcg64Mcg::seed_from_u64(seed),
            glitch_done,
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &MocapSettings {
        &self.settings
    }

    /// Samples the frame captured at `time_s` from the true poses, one per drone in order.
    pub fn capture(&mut self, time_s: f64, truth: &[MeasuredPose]) -> Vec<MocapSample> {
        let position_noise = gaussian(self.settings.position_noise_m);
        let orientation_noise = gaussian(self.settings.orientation_noise_rad);
        let mut out = Vec::with_capacity(truth.len());
        for (drone, pose) in truth.iter().enumerate() {
            // Draw the noise first so that the random stream does not depend on the events.
            let dp = Vector3::from_fn(|_, _| position_noise.sample(&mut self.rng));
            let dq = Vector3::from_fn(|_, _| orientation_noise.sample(&mut self.rng));
            let dropped = self.rng.random::<f64>() < self.settings.dropout_probability;
            let lost = self
                .settings
                .tracking_losses
                .iter()
                .any(|l| l.drone == drone && time_s >= l.start_s && time_s < l.end_s);
            if lost {
                out.push(MocapSample {
                    pose: None,
                    event: Some(MocapEvent::TrackingLoss),
                });
                continue;
            }
            if dropped {
                out.push(MocapSample {
                    pose: None,
                    event: Some(MocapEvent::Dropout),
                });
                continue;
            }
            let mut reported = MeasuredPose {
                position_in_world_m: pose.position_in_world_m + dp,
                world_from_body: UnitQuaternion::from_scaled_axis(dq) * pose.world_from_body,
            };
            let mut event = None;
            for (k, glitch) in self.settings.glitches.iter().enumerate() {
                if glitch.drone == drone && !self.glitch_done[k] && time_s >= glitch.time_s {
                    self.glitch_done[k] = true;
                    reported.position_in_world_m += glitch.offset_m;
                    event = Some(MocapEvent::Glitch);
                }
            }
            out.push(MocapSample {
                pose: Some(reported),
                event,
            });
        }
        out
    }
}

fn gaussian(sigma: f64) -> Normal<f64> {
    // σ is validated ≥ 0 and finite by the scenario; Normal::new only rejects a non-finite σ.
    Normal::new(0.0, sigma).unwrap_or_else(|_| unreachable!("validated noise σ = {sigma}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> MocapSettings {
        MocapSettings {
            rate_hz: 240.0,
            position_noise_m: 0.001,
            orientation_noise_rad: 0.002,
            latency_s: 0.004,
            dropout_probability: 0.1,
            glitches: vec![Glitch {
                drone: 1,
                time_s: 0.5,
                offset_m: Vector3::new(0.3, 0.0, 0.0),
            }],
            tracking_losses: vec![TrackingLoss {
                drone: 0,
                start_s: 1.0,
                end_s: 1.5,
            }],
        }
    }

    #[test]
    fn noise_statistics_dropouts_glitch_and_loss() {
        let mut mocap = MocapEmulator::new(settings(), 3);
        let truth = [MeasuredPose::identity(); 2];
        let (mut sum_sq, mut count, mut dropouts, mut glitches, mut losses) = (0.0, 0, 0, 0, 0);
        for k in 0..2400 {
            let t = k as f64 / 240.0;
            for (d, s) in mocap.capture(t, &truth).iter().enumerate() {
                match s.event {
                    Some(MocapEvent::Dropout) => dropouts += 1,
                    Some(MocapEvent::TrackingLoss) => {
                        assert!(d == 0 && (1.0..1.5).contains(&t));
                        losses += 1;
                    }
                    Some(MocapEvent::Glitch) => {
                        glitches += 1;
                        assert!((s.pose.unwrap().position_in_world_m.x - 0.3).abs() < 0.01);
                    }
                    None => {
                        let p = s.pose.unwrap().position_in_world_m;
                        sum_sq += p.coords.norm_squared();
                        count += 3;
                    }
                }
            }
        }
        let sigma = (sum_sq / count as f64).sqrt();
        assert!((sigma - 0.001).abs() < 0.00005, "σ = {sigma}");
        assert_eq!(glitches, 1);
        assert_eq!(losses, 120);
        let expected = 0.1 * (4800 - 120) as f64;
        assert!(
            (dropouts as f64 - expected).abs() < 4.0 * expected.sqrt(),
            "{dropouts}"
        );
    }

    #[test]
    fn neighbouring_seeds_give_different_noise() {
        let truth = [MeasuredPose::identity()];
        let a = MocapEmulator::new(settings(), 2).capture(0.0, &truth);
        let b = MocapEmulator::new(settings(), 3).capture(0.0, &truth);
        assert_ne!(a, b);
    }

    #[test]
    fn same_seed_same_frames() {
        let truth = [MeasuredPose::new(
            nalgebra::Point3::new(1.0, 2.0, 3.0),
            UnitQuaternion::identity(),
        )];
        let mut a = MocapEmulator::new(settings(), 9);
        let mut b = MocapEmulator::new(settings(), 9);
        for k in 0..100 {
            assert_eq!(
                a.capture(k as f64 * 0.01, &truth),
                b.capture(k as f64 * 0.01, &truth)
            );
        }
    }
}
