//! Which way is up: converting poses from a Y-up motion-capture world to quadtwin's Z-up world.
//!
//! quadtwin's world frame is right-handed with Z up (see the README, "Frames and units").
//! OptiTrack Motive's default world frame is right-handed with **Y up**: seen from the default
//! camera, x points right, y up and z toward the viewer, so the floor is the x–z plane.
//!
//! The conversion is the rotation `z_up_from_y_up` = Rx(+90°), which maps the Motive axes to
//!
//! | Motive (Y up) | quadtwin (Z up) |
//! |---|---|
//! | +x (right) | +x |
//! | +y (up) | +z |
//! | +z (toward the viewer) | −y |
//!
//! so a position `(x, y, z)` in Motive becomes `(x, −z, y)`. A rigid body's own axes are defined
//! in Motive's convention too (its local Y is up when it was created level), so the orientation is
//! conjugated, not just rotated: `world_from_body' = R · world_from_body · R⁻¹`. For a quaternion
//! that rotates the vector part like a position and keeps the scalar part:
//! `(w, x, y, z)` becomes `(w, x, −z, y)`. A body level in Motive is level in quadtwin, a yaw
//! about Motive's +y is the same yaw about quadtwin's +z.

use nalgebra::{Point3, Quaternion, UnitQuaternion};

/// The up axis of a recording's world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// Z up, as quadtwin and ROS (REP 103): poses are used as they are.
    #[default]
    Z,
    /// Y up, as OptiTrack Motive's default: poses go through [`y_up_to_z_up`].
    Y,
}

/// Converts a pose from Motive's Y-up world (x right, y up, z toward the viewer) to quadtwin's
/// Z-up world: position `(x, y, z)` → `(x, −z, y)`, orientation conjugated by Rx(+90°)
/// (quaternion `(w, x, y, z)` → `(w, x, −z, y)`). See the [module docs](self) for the derivation.
///
/// The mapping is an exact permutation with one sign change, so it adds no rounding error and
/// keeps the quaternion's norm.
pub fn y_up_to_z_up(
    position: Point3<f64>,
    world_from_body: UnitQuaternion<f64>,
) -> (Point3<f64>, UnitQuaternion<f64>) {
    let q = world_from_body.quaternion();
    let converted = Quaternion::new(q.w, q.i, -q.k, q.j);
    (
        Point3::new(position.x, -position.z, position.y),
        UnitQuaternion::new_unchecked(converted),
    )
}

/// The inverse of [`y_up_to_z_up`]: from quadtwin's Z-up world back to Motive's Y-up world
/// (position `(x, y, z)` → `(x, z, −y)`, quaternion `(w, x, y, z)` → `(w, x, z, −y)`), as the
/// Motive emulator streams it.
pub fn z_up_to_y_up(
    position: Point3<f64>,
    world_from_body: UnitQuaternion<f64>,
) -> (Point3<f64>, UnitQuaternion<f64>) {
    let q = world_from_body.quaternion();
    let converted = Quaternion::new(q.w, q.i, q.k, -q.j);
    (
        Point3::new(position.x, position.z, -position.y),
        UnitQuaternion::new_unchecked(converted),
    )
}

/// Converts a Z-up pose to the world `up_axis` names (none for [`UpAxis::Z`]); the inverse of
/// [`to_z_up`].
pub fn from_z_up(
    up_axis: UpAxis,
    position: Point3<f64>,
    world_from_body: UnitQuaternion<f64>,
) -> (Point3<f64>, UnitQuaternion<f64>) {
    match up_axis {
        UpAxis::Z => (position, world_from_body),
        UpAxis::Y => z_up_to_y_up(position, world_from_body),
    }
}

/// Applies the conversion `up_axis` calls for (none for [`UpAxis::Z`]).
pub fn to_z_up(
    up_axis: UpAxis,
    position: Point3<f64>,
    world_from_body: UnitQuaternion<f64>,
) -> (Point3<f64>, UnitQuaternion<f64>) {
    match up_axis {
        UpAxis::Z => (position, world_from_body),
        UpAxis::Y => y_up_to_z_up(position, world_from_body),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use std::f64::consts::FRAC_PI_2;

    fn z_up_from_y_up() -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2)
    }

    #[test]
    fn permutation_equals_the_rotation_it_documents() {
        let r = z_up_from_y_up();
        let p = Point3::new(0.3, 1.7, -2.2);
        let q = UnitQuaternion::from_euler_angles(0.2, -0.4, 1.1);
        let (p2, q2) = y_up_to_z_up(p, q);
        assert!((p2 - r * p).norm() < 1e-12);
        assert!(q2.angle_to(&(r * q * r.inverse())) < 1e-12);
    }

    #[test]
    fn motive_axes_map_to_quadtwin_axes() {
        let id = UnitQuaternion::identity();
        let up = y_up_to_z_up(Point3::new(0.0, 1.0, 0.0), id).0;
        let toward_viewer = y_up_to_z_up(Point3::new(0.0, 0.0, 1.0), id).0;
        let right = y_up_to_z_up(Point3::new(1.0, 0.0, 0.0), id).0;
        assert_eq!(up, Point3::new(0.0, 0.0, 1.0));
        assert_eq!(toward_viewer, Point3::new(0.0, -1.0, 0.0));
        assert_eq!(right, Point3::new(1.0, 0.0, 0.0));
        // A level body stays level.
        assert_eq!(y_up_to_z_up(up, id).1, id);
    }

    #[test]
    fn known_motive_pose_a_drone_yawed_and_pitched() {
        // A drone 1.5 m above the floor of a Motive (Y-up) volume, 2 m toward the viewer,
        // yawed +90° about Motive's up axis (+y).
        let yaw_about_y = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
        let (p, q) = y_up_to_z_up(Point3::new(1.0, 1.5, 2.0), yaw_about_y);
        assert_eq!(p, Point3::new(1.0, -2.0, 1.5));
        // In quadtwin that is a yaw of +90° about +z: roll 0, pitch 0, yaw π/2.
        let (roll, pitch, yaw) = q.euler_angles();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12, "{roll} {pitch}");
        assert!((yaw - FRAC_PI_2).abs() < 1e-12, "{yaw}");

        // A rotation of −30° about Motive's +z (toward the viewer) tips the body's nose (+x)
        // from Motive +x toward −y (down). In quadtwin the nose tips toward −z: a pitch of +30°
        // about +y (nose down, accelerating toward +x).
        let tip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -30f64.to_radians());
        let (_, q) = y_up_to_z_up(Point3::origin(), tip);
        let forward = q * Vector3::x();
        assert!((forward - Vector3::new(30f64.to_radians().cos(), 0.0, -0.5)).norm() < 1e-12);
        let (roll, pitch, yaw) = q.euler_angles();
        assert!(roll.abs() < 1e-12 && yaw.abs() < 1e-12);
        assert!((pitch - 30f64.to_radians()).abs() < 1e-12, "{pitch}");
    }

    proptest::proptest! {
        #[test]
        fn z_up_to_y_up_inverts_y_up_to_z_up(
            x in -100.0..100.0f64, y in -100.0..100.0f64, z in -100.0..100.0f64,
            roll in -3.1..3.1f64, pitch in -1.5..1.5f64, yaw in -3.1..3.1f64,
        ) {
            let p = Point3::new(x, y, z);
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let (p1, q1) = z_up_to_y_up(p, q);
            let (p2, q2) = y_up_to_z_up(p1, q1);
            proptest::prop_assert_eq!(p2, p);
            proptest::prop_assert!(q2.angle_to(&q) < 1e-12);
            let (p3, q3) = z_up_to_y_up(y_up_to_z_up(p, q).0, y_up_to_z_up(p, q).1);
            proptest::prop_assert_eq!(p3, p);
            proptest::prop_assert!(q3.angle_to(&q) < 1e-12);
            // And it is the rotation R⁻¹ it stands for.
            let r = z_up_from_y_up();
            proptest::prop_assert!((p1 - r.inverse() * p).norm() < 1e-9);
            proptest::prop_assert!(q1.angle_to(&(r.inverse() * q * r)) < 1e-9);
        }
    }

    #[test]
    fn z_up_is_the_identity() {
        let p = Point3::new(1.0, 2.0, 3.0);
        let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        assert_eq!(to_z_up(UpAxis::Z, p, q), (p, q));
        assert_eq!(to_z_up(UpAxis::Y, p, q), y_up_to_z_up(p, q));
    }
}
