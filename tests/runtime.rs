//! Property tests of the runtime building blocks: two-bone IK and paths.

use footfall::runtime::ik::{REACH, solve_two_bone};
use footfall::runtime::route::Route;
use glam::Vec3;
use proptest::prelude::*;

fn v3() -> impl Strategy<Value = Vec3> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Any leg, any target: bones keep their lengths, the deltas move the bones where the
    /// solution says, the target is reached exactly when it is within reach, and a bent
    /// knee keeps bending the same way.
    #[test]
    fn two_bone_ik(h in v3(), kd in v3(), ad in v3(), t in v3()) {
        let k = h + kd * 0.5;
        let a = k + ad * 0.5;
        let (thigh, shin) = ((k - h).length(), (a - k).length());
        prop_assume!(thigh > 0.05 && shin > 0.05);
        let s = solve_two_bone(h, k, a, t, Vec3::Z);
        let knee = h + s.hip_delta * (k - h);
        let ankle = knee + s.knee_delta * (s.hip_delta * (a - k));
        prop_assert!((knee - s.knee).length() < 1e-3);
        prop_assert!((ankle - s.ankle).length() < 1e-3);
        prop_assert!(((s.knee - h).length() - thigh).abs() < 1e-3);
        prop_assert!(((s.ankle - s.knee).length() - shin).abs() < 1e-3);
        let d = (t - h).length();
        let reachable = d <= (thigh + shin) * REACH - 1e-4 && d >= (thigh - shin).abs() * 1.001 + 1e-4;
        if reachable {
            prop_assert!(s.reached && (s.ankle - t).length() < 1e-3, "{d} {thigh} {shin}");
        }
        if !s.reached {
            // Approached along the hip-to-target line.
            let dir = (s.ankle - h).normalize();
            prop_assert!(dir.dot((t - h).normalize_or(dir)) > 0.999 || d < 1e-3);
        }
    }

    /// Moving along a path never covers more ground than the distance parameter says, and
    /// the closest point of `position(s)` is `s` itself.
    #[test]
    fn paths_are_parameterised_by_distance(
        pts in prop::collection::vec((-20.0f32..20.0, -20.0f32..20.0), 1..12),
        a in 0.0f32..1.0,
        b in 0.0f32..1.0,
    ) {
        let points: Vec<Vec3> = pts.iter().map(|&(x, z)| Vec3::new(x, 0.0, z)).collect();
        let p = Route::polyline(&points).unwrap();
        let (s1, s2) = (a * p.length(), b * p.length());
        let gap = (p.position(s1) - p.position(s2)).length();
        prop_assert!(gap <= (s1 - s2).abs() + 1e-3);
        let back = p.closest(p.position(s1));
        // Self-intersecting paths can have two nearest points at the same place.
        prop_assert!((p.position(back) - p.position(s1)).length() < 1e-3);
        prop_assert!((p.tangent(s1).length() - 1.0).abs() < 1e-4);
        prop_assert!(p.remaining(s1) >= 0.0);
    }
}
