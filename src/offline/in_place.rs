//! Clips that walk on the spot (store animation's "in place": the root barely moves while
//! the feet cycle) get the root motion that keeps each planted foot still, so strides,
//! features, the bake and the runtime treat them like captured root motion.
//!
//! A foot is taken as planted while its ankle is in the lowest share of its height range
//! (at least 1 cm above its lowest point). From each frame to the next with a foot planted
//! on both, the root moves by the opposite of that foot's horizontal step in the clip (a
//! foot planted on a treadmill moves back at the walking speed), so the foot stays where it
//! is; steps with no planted foot (a run's flight) are interpolated between their
//! neighbours. The steps, summed, are added to the root joint's translation.

use glam::Vec3;

use crate::anim::{Clip, PoseColumns};
use crate::offline::rig_detect::LegChain;

/// The root moves less than this many leg lengths over the clip.
const STILL_ROOT: f32 = 0.35;
/// Some foot moves back and forth relative to the root by more than this many leg lengths.
const CYCLING_FEET: f32 = 0.3;
/// A foot is planted in this lowest share of its height range.
const PLANTED_SHARE: f32 = 0.25;

/// What was reconstructed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct InPlace {
    /// Mean horizontal speed of the reconstructed root, m/s.
    pub speed: f32,
    /// Distance it travels over the clip, metres.
    pub distance: f32,
    /// Share of the frames with some foot planted.
    pub planted_share: f32,
}

/// Whether the clip walks on the spot: the body (the middle of the hip joints) travels less
/// than [`STILL_ROOT`] leg lengths while some foot moves back and forth relative to it by
/// more than [`CYCLING_FEET`].
pub fn walks_on_the_spot(model: &PoseColumns, chains: &[LegChain]) -> bool {
    let n = model.frames();
    if n < 3 || chains.is_empty() {
        return false;
    }
    let leg = leg_length(model, chains);
    let flat = |p: Vec3| Vec3::new(p.x, 0.0, p.z);
    let body = |f: usize| {
        chains
            .iter()
            .map(|c| flat(model.translation(c.hip, f)))
            .sum::<Vec3>()
            / chains.len() as f32
    };
    let mut travel = 0.0f32;
    for f in 1..n {
        travel += (body(f) - body(f - 1)).length();
    }
    let cycling = chains.iter().any(|c| {
        let rel: Vec<Vec3> = (0..n)
            .map(|f| flat(model.translation(c.ankle, f)) - body(f))
            .collect();
        let lo = rel
            .iter()
            .fold(Vec3::splat(f32::INFINITY), |a, &b| a.min(b));
        let hi = rel
            .iter()
            .fold(Vec3::splat(f32::NEG_INFINITY), |a, &b| a.max(b));
        (hi - lo).max_element() > CYCLING_FEET * leg
    });
    leg > 0.0 && travel < STILL_ROOT * leg && cycling
}

/// Mean rest length of the legs (hip to knee to ankle, first frame).
fn leg_length(model: &PoseColumns, chains: &[LegChain]) -> f32 {
    let p = |j: usize| model.translation(j, 0);
    chains
        .iter()
        .map(|c| (p(c.knee) - p(c.hip)).length() + (p(c.ankle) - p(c.knee)).length())
        .sum::<f32>()
        / chains.len().max(1) as f32
}

/// Adds to the root joint (joint 0) the motion that keeps the planted feet still, and
/// returns what it did; `model` are the clip's model-space poses (updated).
pub fn reconstruct_root_motion(
    clip: &mut Clip,
    model: &mut PoseColumns,
    chains: &[LegChain],
) -> InPlace {
    reconstruct_with(clip, model, chains, f32::INFINITY)
}

/// [`reconstruct_root_motion`] taking a foot as planted no higher than `rise` leg lengths
/// above its lowest (for a run whose feet fly high: a quarter of their height range takes
/// in low frames of the swing, and the stance feet slide too fast for the stride analysis
/// to find their plants).
pub fn reconstruct_root_motion_low(
    clip: &mut Clip,
    model: &mut PoseColumns,
    chains: &[LegChain],
) -> InPlace {
    reconstruct_with(clip, model, chains, LOW_PLANT_RISE)
}

/// A foot is planted no higher than this many leg lengths above its lowest, in
/// [`reconstruct_root_motion_low`].
const LOW_PLANT_RISE: f32 = 0.05;

fn reconstruct_with(
    clip: &mut Clip,
    model: &mut PoseColumns,
    chains: &[LegChain],
    rise: f32,
) -> InPlace {
    let n = clip.frames();
    let dt = clip.frame_time as f32;
    let leg = leg_length(model, chains);
    let flat = |p: Vec3| Vec3::new(p.x, 0.0, p.z);
    // Per foot: planted frames (lowest quarter of the ankle's height range).
    let planted: Vec<Vec<bool>> = chains
        .iter()
        .map(|c| {
            let h: Vec<f32> = (0..n).map(|f| model.translation(c.ankle, f).y).collect();
            let lo = h.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = h.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let cut = lo + (PLANTED_SHARE * (hi - lo)).max(0.01).min(rise * leg);
            h.iter().map(|&y| y <= cut).collect()
        })
        .collect();
    // The root's step from each frame to the next where some foot is planted on both: the
    // opposite of that foot's step in the clip, so it stays exactly where it is.
    let steps: Vec<Option<Vec3>> = (1..n)
        .map(|f| {
            let feet: Vec<Vec3> = chains
                .iter()
                .zip(&planted)
                .filter(|(_, p)| p[f - 1] && p[f])
                .map(|(c, _)| {
                    flat(model.translation(c.ankle, f) - model.translation(c.ankle, f - 1))
                })
                .collect();
            (!feet.is_empty()).then(|| -feet.iter().copied().sum::<Vec3>() / feet.len() as f32)
        })
        .collect();
    let known = steps.iter().filter(|v| v.is_some()).count();
    let distance = add_root_steps(clip, &steps);
    *model = clip.model_poses();
    let duration = (n.max(2) - 1) as f32 * dt;
    InPlace {
        speed: distance / duration,
        distance,
        planted_share: known as f32 / steps.len().max(1) as f32,
    }
}

/// Adds to the root joint (joint 0) the per-frame steps `steps` (from each frame to the
/// next; `None` where no foot is planted on both: a run's flight, interpolated between the
/// nearest that have one). Returns the distance the steps add up to.
fn add_root_steps(clip: &mut Clip, steps: &[Option<Vec3>]) -> f32 {
    let m = steps.len();
    let filled: Vec<Vec3> = (0..m)
        .map(|f| {
            if let Some(v) = steps[f] {
                return v;
            }
            let before = (0..f).rev().find_map(|k| steps[k].map(|v| (k, v)));
            let after = (f + 1..m).find_map(|k| steps[k].map(|v| (k, v)));
            match (before, after) {
                (Some((i, a)), Some((j, b))) => a + (b - a) * ((f - i) as f32 / (j - i) as f32),
                (Some((_, a)), None) | (None, Some((_, a))) => a,
                (None, None) => Vec3::ZERO,
            }
        })
        .collect();
    let mut offset = Vec3::ZERO;
    let mut distance = 0.0f32;
    for f in 0..clip.frames() {
        if f > 0 {
            offset += filled[f - 1];
            distance += filled[f - 1].length();
        }
        let t = clip.local.translation(0, f);
        clip.local.set_translation(0, f, t + offset);
    }
    distance
}

/// Corrects a reconstructed clip's root motion by the plants its stride analysis finds
/// (`plants`, per leg: clip frame ranges) and its footbases (`footbase`, per leg: world
/// positions per frame): from each frame to the next, the root takes the opposite of the
/// mean footbase step of the feet planted on both, so each planted footbase stays where it
/// is. Returns the largest correction of a step, metres.
pub fn refine_root_motion(
    clip: &mut Clip,
    plants: &[Vec<crate::offline::strides::Plant>],
    footbase: &[Vec<Vec3>],
) -> f32 {
    let n = clip.frames();
    let flat = |p: Vec3| Vec3::new(p.x, 0.0, p.z);
    let steps: Vec<Option<Vec3>> = (1..n)
        .map(|f| {
            let feet: Vec<Vec3> = plants
                .iter()
                .zip(footbase)
                .filter(|(p, _)| p.iter().any(|p| p.start < f && f <= p.end))
                .map(|(_, fb)| flat(fb[f] - fb[f - 1]))
                .collect();
            (!feet.is_empty()).then(|| -feet.iter().copied().sum::<Vec3>() / feet.len() as f32)
        })
        .collect();
    let worst = steps
        .iter()
        .flatten()
        .map(|v| v.length())
        .fold(0.0f32, f32::max);
    // Where no foot is planted, the correction is interpolated (not the step: the root
    // already moves there).
    add_root_steps(clip, &steps);
    worst
}
