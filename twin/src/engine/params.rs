//! The twin's settings, validated from the config's `[twin]` section.

use quadtwin_model::ModelError;
use quadtwin_model::config_bounds as bounds;

use crate::twin_section::TwinSection;

/// The twin's settings, validated from the `[twin]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinParams {
    /// Delay from capture to the drones acting on it, s.
    pub latency_s: f64,
    /// Attitude model substep rate, Hz.
    pub model_rate_hz: f64,
    /// Deviation threshold, rad.
    pub threshold_rad: f64,
    /// Hysteresis release fraction.
    pub release_fraction: f64,
    /// Deviation persistence, s.
    pub persistence_s: f64,
    /// Least time a drone is not judged after (re)initialization, s (the judging rule decides
    /// when after that).
    pub warmup_s: f64,
    /// The judging rule's twins agree within this fraction of the threshold…
    pub judge_agree_fraction: f64,
    /// …for this long, s.
    pub judge_agree_s: f64,
    /// Inputs missing this long make the drones they reach not judged, s (`None`: from the
    /// estimator and attitude-loop time constants, see [`judging`]).
    pub stale_input_s: Option<f64>,
    /// Glitch speed, m/s.
    pub glitch_speed_m_s: f64,
    /// Glitch minimum jump, m.
    pub glitch_min_jump_m: f64,
    /// Missing frames that make a dropout.
    pub dropout_min_frames: u32,
    /// Gap that makes a tracking loss, s.
    pub tracking_loss_s: f64,
    /// Disturbance force threshold, N.
    pub disturbance_threshold_n: f64,
    /// Disturbance persistence, s.
    pub disturbance_persistence_s: f64,
    /// Disturbance comparison window, s.
    pub disturbance_window_s: f64,
}

impl TwinParams {
    /// Validates the `[twin]` section (time source and up axis are the reader's business).
    pub fn from_section(t: &TwinSection) -> Result<Self, ModelError> {
        let latency_s = bounds::LATENCY_S.check("twin.latency_s", t.latency_s)?;
        let release_fraction =
            bounds::FRACTION.check("twin.release_fraction", t.release_fraction)?;
        if t.dropout_min_frames > bounds::DROPOUT_MIN_FRAMES {
            return Err(ModelError::OutOfRange {
                key: "twin.dropout_min_frames".into(),
                value: f64::from(t.dropout_min_frames),
                range: format!("[0, {}]", bounds::DROPOUT_MIN_FRAMES),
            });
        }
        let dropout_min_frames = t.dropout_min_frames.max(1);
        Ok(Self {
            latency_s,
            model_rate_hz: bounds::MODEL_RATE_HZ.check("twin.model_rate_hz", t.model_rate_hz)?,
            threshold_rad: bounds::THRESHOLD_DEG
                .check("twin.threshold_deg", t.threshold_deg)?
                .to_radians(),
            release_fraction,
            persistence_s: bounds::TWIN_DURATION_S.check("twin.persistence_s", t.persistence_s)?,
            warmup_s: bounds::WARMUP_S.check("twin.warmup_s", t.warmup_s)?,
            judge_agree_fraction: bounds::FRACTION
                .check("twin.judge_agree_fraction", t.judge_agree_fraction)?,
            judge_agree_s: bounds::TWIN_DURATION_S.check("twin.judge_agree_s", t.judge_agree_s)?,
            stale_input_s: t
                .stale_input_s
                .map(|v| bounds::TWIN_DURATION_S.check("twin.stale_input_s", v))
                .transpose()?,
            glitch_speed_m_s: bounds::GLITCH_SPEED_M_S
                .check("twin.glitch_speed_m_s", t.glitch_speed_m_s)?,
            glitch_min_jump_m: bounds::GLITCH_MIN_JUMP_M
                .check("twin.glitch_min_jump_m", t.glitch_min_jump_m)?,
            dropout_min_frames,
            tracking_loss_s: bounds::TWIN_DURATION_S
                .check("twin.tracking_loss_s", t.tracking_loss_s)?,
            disturbance_threshold_n: bounds::DISTURBANCE_THRESHOLD_N
                .check("twin.disturbance_threshold_n", t.disturbance_threshold_n)?,
            disturbance_persistence_s: bounds::TWIN_DURATION_S.check(
                "twin.disturbance_persistence_s",
                t.disturbance_persistence_s,
            )?,
            disturbance_window_s: bounds::TWIN_DURATION_S
                .check("twin.disturbance_window_s", t.disturbance_window_s)?,
        })
    }
}
