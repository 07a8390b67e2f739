//! Optional onboard channels a lab may record next to the mocap poses: per drone, the
//! firmware's attitude **estimate** and the attitude **set-point** it commands.
//!
//! # Topics
//!
//! A channel is an onboard channel of a drone when
//!
//! 1. its topic is a key of [`crate::ReaderOptions::onboard`] (the formation config's
//!    `[twin.onboard]` table), which names the drone and the kind; or else
//! 2. its topic follows the convention `/<drone>/onboard/attitude` (estimate) or
//!    `/<drone>/onboard/attitude_setpoint` (set-point) — the pair PX4 names
//!    `vehicle_attitude` / `vehicle_attitude_setpoint`, under the drone's namespace as
//!    Crazyswarm2 puts every per-drone topic (`/cf231/pose`).
//!
//! and its schema is one of [`crate::decode::attitude`]: `QuaternionStamped` or
//! `Vector3Stamped` (roll, pitch, yaw in rad) for either kind, `sensor_msgs/Imu` (its
//! orientation) for an estimate. An onboard channel in another schema is an unknown schema (a
//! counted skip), as is any other channel the reader does not decode.
//!
//! # Frames
//!
//! The attitude is taken as world_from_body in quadtwin's convention (world Z up, body x
//! forward, z up; ZYX roll, pitch, yaw) whatever the `up_axis` of the mocap stream: a bridge
//! from a NED/FRD firmware (PX4) must convert. quadtwin's simulator writes them so.

use std::fmt;

use nalgebra::Vector3;

use crate::discovery::topic_namespace;
use crate::time::Nanos;

/// Topic suffix of the attitude estimate: `/<drone>/onboard/attitude`.
pub const ESTIMATE_TOPIC_SUFFIX: &str = "onboard/attitude";
/// Topic suffix of the attitude set-point: `/<drone>/onboard/attitude_setpoint`.
pub const SETPOINT_TOPIC_SUFFIX: &str = "onboard/attitude_setpoint";

/// Which onboard signal a channel carries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum OnboardKind {
    /// What the drone's estimator believes its attitude is.
    #[default]
    Estimate,
    /// The attitude the drone's controllers command (Θ^d of eq. 12).
    Setpoint,
}

impl OnboardKind {
    /// Both kinds.
    pub const ALL: [Self; 2] = [Self::Estimate, Self::Setpoint];

    /// `"estimate"` or `"setpoint"`, as in the config.
    pub fn name(self) -> &'static str {
        match self {
            Self::Estimate => "estimate",
            Self::Setpoint => "setpoint",
        }
    }

    /// The kind named `name` (`"estimate"` or `"setpoint"`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The conventional topic of this kind for `drone`.
    pub fn topic(self, drone: &str) -> String {
        let suffix = match self {
            Self::Estimate => ESTIMATE_TOPIC_SUFFIX,
            Self::Setpoint => SETPOINT_TOPIC_SUFFIX,
        };
        format!("/{drone}/{suffix}")
    }
}

impl fmt::Display for OnboardKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which drone and signal an onboard channel carries.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct OnboardChannel {
    /// The drone (as named in the config).
    pub drone: String,
    /// Estimate or set-point.
    pub kind: OnboardKind,
}

/// The onboard channel a topic names by convention: `/<drone>/onboard/attitude` or
/// `/<drone>/onboard/attitude_setpoint`.
pub fn conventional_channel(topic: &str) -> Option<OnboardChannel> {
    let drone = topic_namespace(topic)?;
    OnboardKind::ALL
        .into_iter()
        .find(|kind| kind.topic(drone) == topic)
        .map(|kind| OnboardChannel {
            drone: drone.to_owned(),
            kind,
        })
}

/// One onboard attitude sample, checked (finite, unit quaternion) and as Euler angles.
#[derive(Debug, Clone, PartialEq)]
pub struct OnboardMessage {
    /// The channel's topic.
    pub topic: String,
    /// The drone it belongs to.
    pub drone: String,
    /// Estimate or set-point.
    pub kind: OnboardKind,
    /// MCAP log time.
    pub log_time: Nanos,
    /// Header stamp, when set.
    pub stamp: Option<Nanos>,
    /// (roll, pitch, yaw), rad, ZYX, world_from_body.
    pub rpy_rad: Vector3<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventional_topics() {
        assert_eq!(
            conventional_channel("/uav1/onboard/attitude"),
            Some(OnboardChannel {
                drone: "uav1".into(),
                kind: OnboardKind::Estimate
            })
        );
        assert_eq!(
            conventional_channel("/cf2/onboard/attitude_setpoint").map(|c| c.kind),
            Some(OnboardKind::Setpoint)
        );
        for other in [
            "/uav1/pose",
            "/onboard/attitude",
            "/uav1/onboard/attitude/x",
            "uav1/onboard/attitude_sp",
        ] {
            assert_eq!(conventional_channel(other), None, "{other}");
        }
        assert_eq!(
            OnboardKind::from_name("setpoint"),
            Some(OnboardKind::Setpoint)
        );
        assert_eq!(OnboardKind::from_name("desired"), None);
    }
}
