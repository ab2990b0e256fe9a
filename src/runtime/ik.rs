//! Two-bone IK (hip → knee → ankle) by the law of cosines, keeping the animated knee plane.
//!
//! The knee's new position lies in the plane of the hip, the animated knee and the target;
//! a straight leg (no plane) bends toward the `pole` hint (the character's forward for a
//! knee). The reach is clamped to `REACH × (thigh + shin)`, so a target out of reach is
//! approached along the hip-to-target line and reported as not reached.

use glam::{Quat, Vec3};

/// Fraction of the leg's full length the solver will extend to (keeps the knee bent).
pub const REACH: f32 = 0.999;

/// The solution for one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoBoneSolution {
    /// New knee position.
    pub knee: Vec3,
    /// New ankle position (the target, or the closest reachable point to it).
    pub ankle: Vec3,
    /// Rotation to apply to the thigh, in world space (pre-multiplied onto its world
    /// rotation).
    pub hip_delta: Quat,
    /// Rotation to apply to the shin, in world space, after the thigh's.
    pub knee_delta: Quat,
    /// Whether the ankle reaches the target.
    pub reached: bool,
}

/// Solves the leg with hip `h`, knee `k` and ankle `a` (world positions) for `target`.
/// Non-finite input leaves the leg as it is (identity deltas, `reached: false`).
pub fn solve_two_bone(h: Vec3, k: Vec3, a: Vec3, target: Vec3, pole: Vec3) -> TwoBoneSolution {
    solve_two_bone_soft(h, k, a, target, pole, 0.0)
}

/// [`solve_two_bone`] with a soft reach: over the last `softness` (a fraction of the chain's
/// length) before full extension the reached distance eases toward it exponentially
/// (Nicholas's soft IK), so the knee never snaps straight as a goal comes into or goes out
/// of reach; the ankle falls short of such goals by at most `softness × length / e`.
pub fn solve_two_bone_soft(
    h: Vec3,
    k: Vec3,
    a: Vec3,
    target: Vec3,
    pole: Vec3,
    softness: f32,
) -> TwoBoneSolution {
    solve_two_bone_bent(h, k, a, target, knee_bend(h, k, a), pole, softness)
}

/// The animated knee's offset from the hip-ankle line: the side the knee bends to, with a
/// length that says how bent it is (zero for a straight leg).
pub fn knee_bend(h: Vec3, k: Vec3, a: Vec3) -> Vec3 {
    let ha = (a - h).normalize_or_zero();
    let v = k - h;
    v - ha * v.dot(ha)
}

/// [`solve_two_bone_soft`] bending the knee toward `bend` (the knee plane contains the
/// hip-target line and `bend`) instead of the animated knee's side; `pole` when `bend` is
/// along that line or zero.
pub fn solve_two_bone_bent(
    h: Vec3,
    k: Vec3,
    a: Vec3,
    target: Vec3,
    bend: Vec3,
    pole: Vec3,
    softness: f32,
) -> TwoBoneSolution {
    let unchanged = TwoBoneSolution {
        knee: k,
        ankle: a,
        hip_delta: Quat::IDENTITY,
        knee_delta: Quat::IDENTITY,
        reached: false,
    };
    if !(h.is_finite() && k.is_finite() && a.is_finite() && target.is_finite()) {
        return unchanged;
    }
    let (thigh, shin) = ((k - h).length(), (a - k).length());
    if thigh < 1e-6 || shin < 1e-6 {
        return unchanged;
    }
    let to_target = target - h;
    let dist = to_target.length();
    let lo = (thigh - shin).abs() * 1.001 + 1e-6;
    let hi = (thigh + shin) * REACH;
    let soft = (softness.clamp(0.0, 0.5) * hi).max(0.0);
    let eased = if soft > 0.0 && dist > hi - soft {
        hi - soft + soft * (1.0 - (-(dist - (hi - soft)) / soft).exp())
    } else {
        dist
    };
    // (`max` then `min`, not `clamp`: with one bone a thousandth of the other `lo`
    // exceeds `hi`, and the leg reaches as far as it can.)
    let c = eased.max(lo).min(hi);
    let u = if dist > 1e-9 {
        to_target / dist
    } else {
        (a - h).normalize_or(-Vec3::Y)
    };
    // Bend direction: `bend` (by default the animated knee's offset from the animated
    // hip-ankle line, so the knee plane and its side are kept), else the pole; then made
    // perpendicular to the new hip-target line.
    let side = |v: Vec3, axis: Vec3| v - axis * v.dot(axis);
    let bend = if bend.is_finite() && bend.length_squared() >= 1e-10 * thigh * thigh {
        bend
    } else {
        pole
    };
    let mut w = side(bend, u);
    if w.length_squared() < 1e-12 {
        w = side(pole, u);
    }
    if w.length_squared() < 1e-12 {
        w = u.any_orthonormal_vector();
    }
    let w = w.normalize();
    let along = (thigh * thigh - shin * shin + c * c) / (2.0 * c);
    let up = (thigh * thigh - along * along).max(0.0).sqrt();
    let knee = h + u * along + w * up;
    let ankle = h + u * c;
    let hip_delta = Quat::from_rotation_arc((k - h) / thigh, (knee - h) / thigh);
    let shin_after = hip_delta * (a - k);
    let knee_delta = Quat::from_rotation_arc(shin_after / shin, (ankle - knee) / shin);
    TwoBoneSolution {
        knee,
        ankle,
        hip_delta,
        knee_delta,
        reached: (dist - c).abs() < 1e-5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(h: Vec3, k: Vec3, a: Vec3, t: Vec3) -> TwoBoneSolution {
        let s = solve_two_bone(h, k, a, t, Vec3::Z);
        // Applying the deltas to the bones lands where the solution says.
        let knee = h + s.hip_delta * (k - h);
        let ankle = knee + s.knee_delta * (s.hip_delta * (a - k));
        assert!((knee - s.knee).length() < 1e-4, "{knee} vs {}", s.knee);
        assert!((ankle - s.ankle).length() < 1e-4, "{ankle} vs {}", s.ankle);
        // Bone lengths kept.
        assert!(((s.knee - h).length() - (k - h).length()).abs() < 1e-4);
        assert!(((s.ankle - s.knee).length() - (a - k).length()).abs() < 1e-4);
        s
    }

    #[test]
    fn reaches_targets_and_keeps_the_knee_plane() {
        let (h, k, a) = (
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.55, 0.1),
            Vec3::new(0.0, 0.1, 0.0),
        );
        for t in [
            Vec3::new(0.0, 0.2, 0.3),
            Vec3::new(0.1, 0.3, -0.2),
            Vec3::new(0.0, 0.6, 0.0),
        ] {
            let s = check(h, k, a, t);
            assert!(s.reached);
            assert!((s.ankle - t).length() < 1e-4);
            // The knee stays in front (the animated plane is x = 0 with the knee at +z).
            if t.x == 0.0 {
                assert!(s.knee.x.abs() < 1e-4 && s.knee.z > 0.0);
            }
        }
    }

    #[test]
    fn a_leg_with_a_vanishing_bone_does_not_panic() {
        // A damaged database gave a shin of 0.1 mm under a 30 cm thigh: the reach's lower
        // bound (the bones' difference) lies above its upper one.
        let (h, k, a) = (
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.7, 0.01),
            Vec3::new(0.0, 0.6999, 0.01),
        );
        for t in [Vec3::new(0.0, 0.5, 0.2), h, Vec3::new(0.0, -3.0, 0.0)] {
            let s = solve_two_bone_soft(h, k, a, t, Vec3::Z, 0.06);
            assert!(s.knee.is_finite() && s.ankle.is_finite());
            assert!(!s.reached || (s.ankle - t).length() < 1e-3);
        }
    }

    #[test]
    fn degenerate_legs_are_handled() {
        let (h, a) = (Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.1, 0.0));
        // A straight leg bends toward the pole.
        let s = check(h, Vec3::new(0.0, 0.55, 0.0), a, Vec3::new(0.0, 0.3, 0.0));
        assert!(s.reached && s.knee.z > 0.0);
        // Out of reach: as close as allowed, along the line, and reported.
        let s = check(h, Vec3::new(0.0, 0.55, 0.05), a, Vec3::new(0.0, -2.0, 0.0));
        assert!(!s.reached);
        assert!(s.ankle.y > -0.0 && s.ankle.y < 0.12);
        // Target at the hip: the leg folds as far as it can.
        let s = check(h, Vec3::new(0.0, 0.55, 0.05), a, h);
        assert!((s.ankle - h).length() < 1e-3);
        // NaN: nothing moves.
        let s = solve_two_bone(h, Vec3::new(0.0, 0.55, 0.05), a, Vec3::NAN, Vec3::Z);
        assert_eq!(s.hip_delta, Quat::IDENTITY);
        assert!(!s.reached);
    }

    #[test]
    fn soft_reach_eases_into_full_extension() {
        // A straight-down leg of 0.4 + 0.4 m with a slight bend; the target moves down
        // through the soft zone (the last 6 %) and past full extension.
        let (h, k, a) = (
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.6, 0.02),
            Vec3::new(0.0, 0.2, 0.0),
        );
        let length = 0.8 * REACH;
        let soft = 0.06;
        let mut last: Option<f32> = None;
        for i in 0..200 {
            let d = 0.6 + 0.3 * i as f32 / 199.0;
            let t = h - Vec3::Y * d;
            let s = solve_two_bone_soft(h, k, a, t, Vec3::Z, soft);
            let reached = (s.ankle - h).length();
            // Inside the un-eased zone the goal is reached exactly, as without softness.
            if d < length * (1.0 - soft) {
                assert!((reached - d).abs() < 1e-4, "{d}: {reached}");
                let hard = solve_two_bone(h, k, a, t, Vec3::Z);
                assert!((hard.ankle - s.ankle).length() < 1e-5);
            }
            // Never further than the leg, short by at most softness × length / e at full
            // extension, and continuous: no step between neighbouring targets.
            assert!(reached <= length + 1e-5);
            if (d - length).abs() < 1e-3 {
                assert!(
                    d - reached <= soft * length / std::f32::consts::E + 1e-3,
                    "{d}: {reached}"
                );
            }
            if let Some(l) = last {
                assert!(
                    (reached - l).abs() < 0.3 / 199.0 + 1e-5,
                    "{d}: {l} -> {reached}"
                );
            }
            last = Some(reached);
        }
    }
}
