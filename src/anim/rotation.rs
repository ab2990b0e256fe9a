//! Euler angle conventions as they appear in BVH channel lists.

use glam::{EulerRot, Quat, Vec3};

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The X axis.
    X,
    /// The Y axis (up).
    Y,
    /// The Z axis.
    Z,
}

impl Axis {
    /// Unit vector along the axis.
    pub fn unit(self) -> Vec3 {
        match self {
            Axis::X => Vec3::X,
            Axis::Y => Vec3::Y,
            Axis::Z => Vec3::Z,
        }
    }

    /// Index 0, 1 or 2.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Upper-case letter, as written in BVH channel names.
    pub fn letter(self) -> char {
        ['X', 'Y', 'Z'][self as usize]
    }
}

/// The order of three rotation channels, as listed in a BVH `CHANNELS` line.
///
/// BVH composes the listed rotations left to right: `Zrotation Xrotation Yrotation` means
/// `R = Rz · Rx · Ry` (intrinsic Z, then X, then Y). All six orders occur in practice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RotationOrder(pub [Axis; 3]);

impl RotationOrder {
    /// The order from three distinct axes, or `None` if an axis repeats.
    pub fn new(axes: [Axis; 3]) -> Option<Self> {
        let distinct = axes[0] != axes[1] && axes[1] != axes[2] && axes[0] != axes[2];
        distinct.then_some(RotationOrder(axes))
    }

    /// The order's name, e.g. `"ZXY"`.
    pub fn name(self) -> String {
        self.0.iter().map(|a| a.letter()).collect()
    }

    /// The same order as glam names it (intrinsic rotations, applied left to right).
    pub fn glam(self) -> EulerRot {
        use Axis::*;
        match self.0 {
            [X, Y, Z] => EulerRot::XYZ,
            [X, Z, Y] => EulerRot::XZY,
            [Y, X, Z] => EulerRot::YXZ,
            [Y, Z, X] => EulerRot::YZX,
            [Z, X, Y] => EulerRot::ZXY,
            [Z, Y, X] => EulerRot::ZYX,
            _ => unreachable!("RotationOrder::new rejects repeated axes"),
        }
    }

    /// Rotation from angles in radians, given in this order.
    pub fn to_quat(self, angles: [f32; 3]) -> Quat {
        Quat::from_euler(self.glam(), angles[0], angles[1], angles[2])
    }

    /// Angles in radians, in this order, that give `q`.
    pub fn from_quat(self, q: Quat) -> [f32; 3] {
        let (a, b, c) = q.to_euler(self.glam());
        [a, b, c]
    }
}

/// Rotation from angles in degrees about arbitrary axes, composed left to right.
pub fn compose_axis_angles(axes_deg: impl IntoIterator<Item = (Axis, f32)>) -> Quat {
    axes_deg.into_iter().fold(Quat::IDENTITY, |q, (axis, deg)| {
        q * Quat::from_axis_angle(axis.unit(), deg.to_radians())
    })
}

/// Heading (yaw) of a horizontal direction: 0 along +Z, positive toward +X (right-handed, Y up).
pub fn heading_of(dir: Vec3) -> f32 {
    dir.x.atan2(dir.z)
}

/// Rotation about +Y by `yaw` radians.
pub fn yaw_quat(yaw: f32) -> Quat {
    Quat::from_rotation_y(yaw)
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI { r + TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Axis::*;

    const ORDERS: [[Axis; 3]; 6] = [
        [X, Y, Z],
        [X, Z, Y],
        [Y, X, Z],
        [Y, Z, X],
        [Z, X, Y],
        [Z, Y, X],
    ];

    #[test]
    fn glam_euler_matches_bvh_left_to_right_composition() {
        let angles = [0.3f32, -1.1, 2.2];
        for axes in ORDERS {
            let order = RotationOrder::new(axes).unwrap();
            let composed =
                compose_axis_angles(axes.iter().zip(angles).map(|(a, r)| (*a, r.to_degrees())));
            let q = order.to_quat(angles);
            assert!(q.dot(composed).abs() > 1.0 - 1e-6, "{}", order.name());
            let back = order.to_quat(order.from_quat(q));
            assert!(back.dot(q).abs() > 1.0 - 1e-6, "{}", order.name());
        }
    }

    #[test]
    fn heading_convention() {
        assert!(heading_of(Vec3::Z).abs() < 1e-6);
        assert!((heading_of(Vec3::X) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        // yaw_quat(heading) maps +Z onto the direction.
        let d = yaw_quat(heading_of(Vec3::new(1.0, 0.0, 1.0))) * Vec3::Z;
        assert!((d - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
        assert!((wrap_angle(3.5 * std::f32::consts::PI) + 0.5 * std::f32::consts::PI).abs() < 1e-5);
    }
}
