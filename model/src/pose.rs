//! The measured pose: where the motion-capture system saw a body, in the Z-up world.
//!
//! One type for every pose the twin holds — simulated (the mocap emulator's samples), recorded
//! (the MCAP pose reader) and live (NatNet) — so ingest and the model speak the same pose. The
//! messages around it keep their own time and body fields.

use nalgebra::{Point3, UnitQuaternion};

/// A measured pose in the world frame (Z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredPose {
    /// The body origin, as a point in the world frame, m.
    pub position_in_world_m: Point3<f64>,
    /// Attitude, body to world.
    pub world_from_body: UnitQuaternion<f64>,
}

impl MeasuredPose {
    /// A pose at `position_in_world_m` with attitude `world_from_body`.
    pub fn new(position_in_world_m: Point3<f64>, world_from_body: UnitQuaternion<f64>) -> Self {
        Self {
            position_in_world_m,
            world_from_body,
        }
    }

    /// The body at the world origin, level, facing +x.
    pub fn identity() -> Self {
        Self::new(Point3::origin(), UnitQuaternion::identity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_is_the_level_body_at_the_origin() {
        let p = MeasuredPose::identity();
        assert_eq!(p.position_in_world_m, Point3::origin());
        assert!(p.world_from_body.angle() < 1e-15);
        let q = MeasuredPose::new(Point3::new(1.0, 2.0, 3.0), p.world_from_body);
        assert_ne!(p, q);
    }
}
