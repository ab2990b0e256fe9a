//! Reading ground-truth footstep files and checking a clip against them.

use std::path::Path;

use glam::Vec3;

use super::Truth;
use crate::error::{Error, Result};
use crate::offline::ImportedClip;

/// Reads a `<clip>.footsteps.json` file.
pub fn read_truth(path: &Path) -> Result<Truth> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::InvalidArgument(format!("{}: {e}", path.display())))
}

/// How still the planted feet of an imported clip are, against its ground truth.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StanceCheck {
    /// Largest horizontal movement of a pivoting sole point during stance beyond the
    /// plant's own slip, metres: the heel point while the heel rolls down and the foot is
    /// flat, the toe point while the foot is flat and rolls over the toe; the paw
    /// throughout for dogs.
    pub max_slide: f32,
    /// Largest distance between the heel (or paw) point in a flat frame and the truth's
    /// plant position, metres.
    pub max_position_error: f32,
    /// Number of stance frames checked.
    pub frames_checked: usize,
}

/// Checks every ground-truth plant of `truth` on the imported clip, using the rig's sole
/// points.
pub fn check_stance(clip: &ImportedClip, truth: &Truth) -> Result<StanceCheck> {
    let mut out = StanceCheck::default();
    let horizontal = |v: Vec3| Vec3::new(v.x, 0.0, v.z).length();
    for foot in &truth.feet {
        let leg = clip
            .rig
            .legs
            .iter()
            .find(|l| l.name == foot.name)
            .ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "{}: truth names foot `{}`, the rig has {:?}",
                    truth.clip,
                    foot.name,
                    clip.rig.legs.iter().map(|l| &l.name).collect::<Vec<_>>()
                ))
            })?;
        for p in &foot.plants {
            let time = |f: usize| f as f32 / truth.fps;
            // Where the reference point is at `f` (a slipping paw moves through `position`).
            let mid = 0.5 * (p.strike_time + p.off_time);
            let slip = Vec3::from(p.slip);
            let target_at = |f: usize| Vec3::from(p.position) + slip * (time(f) - mid);
            let last = p.end_frame.min(clip.clip.frames().saturating_sub(1));
            // The toe point is still from the flat phase on: its first frame there is the
            // reference.
            let toe_ref = (p.start_frame..=last)
                .find(|&f| time(f) >= p.flat_time[0])
                .map(|f| (leg.toe_tip.position(&clip.model, f), time(f)));
            for f in p.start_frame..=last {
                let t = time(f);
                let heel = leg.heel.position(&clip.model, f);
                let target = target_at(f);
                if t <= p.flat_time[1] {
                    out.max_slide = out.max_slide.max(horizontal(heel - target));
                }
                if t >= p.flat_time[0] && t <= p.flat_time[1] {
                    out.max_position_error = out.max_position_error.max((heel - target).length());
                }
                if let Some((r, t0)) = toe_ref
                    && t >= p.flat_time[0]
                {
                    let toe = leg.toe_tip.position(&clip.model, f);
                    out.max_slide = out.max_slide.max(horizontal(toe - r - slip * (t - t0)));
                }
                out.frames_checked += 1;
            }
        }
    }
    Ok(out)
}

/// How detected plants compare with a clip's ground truth.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantMatch {
    /// Ground-truth plants.
    pub expected: usize,
    /// Detected plants.
    pub found: usize,
    /// Ground-truth plants with no detected plant whose stance frame lies inside them.
    pub missing: usize,
    /// Detected plants whose stance frame lies in no ground-truth plant.
    pub extra: usize,
    /// Largest distance between a matched plant's position and the truth, metres.
    pub worst_position: f32,
    /// Largest difference of start frames of matched plants (truth plants that began
    /// before the clip are not counted), frames.
    pub worst_start: usize,
}

/// Matches detected plants (per foot, in the truth's foot order) to the ground truth: a
/// detected plant matches the truth plant that contains its stance frame.
pub fn match_plants(detected: &[Vec<crate::offline::strides::Plant>], truth: &Truth) -> PlantMatch {
    let mut m = PlantMatch::default();
    for (foot, tf) in truth.feet.iter().enumerate() {
        let found = detected.get(foot).map(Vec::as_slice).unwrap_or(&[]);
        m.expected += tf.plants.len();
        m.found += found.len();
        let mut used = vec![false; tf.plants.len()];
        for d in found {
            match tf
                .plants
                .iter()
                .position(|t| t.start_frame <= d.stance && d.stance <= t.end_frame)
            {
                Some(i) if !used[i] => {
                    used[i] = true;
                    let t = &tf.plants[i];
                    m.worst_position = m
                        .worst_position
                        .max((d.position - Vec3::from(t.position)).length());
                    if !t.starts_before_clip {
                        m.worst_start = m.worst_start.max(d.start.abs_diff(t.start_frame));
                    }
                }
                _ => m.extra += 1,
            }
        }
        m.missing += used.iter().filter(|u| !**u).count();
    }
    m
}
