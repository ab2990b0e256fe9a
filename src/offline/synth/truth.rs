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
    /// Largest horizontal movement of a pivoting sole point during stance, metres: the
    /// heel point while the heel rolls down and the foot is flat, the toe point while the
    /// foot is flat and rolls over the toe; the paw throughout for dogs.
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
            let target = Vec3::from(p.position);
            let time = |f: usize| f as f32 / truth.fps;
            let last = p.end_frame.min(clip.clip.frames().saturating_sub(1));
            // The toe point is still from the flat phase on: its first frame there is the
            // reference.
            let toe_ref = (p.start_frame..=last)
                .find(|&f| time(f) >= p.flat_time[0])
                .map(|f| leg.toe_tip.position(&clip.model, f));
            for f in p.start_frame..=last {
                let t = time(f);
                let heel = leg.heel.position(&clip.model, f);
                if t <= p.flat_time[1] {
                    out.max_slide = out.max_slide.max(horizontal(heel - target));
                }
                if t >= p.flat_time[0] && t <= p.flat_time[1] {
                    out.max_position_error = out.max_position_error.max((heel - target).length());
                }
                if let Some(r) = toe_ref
                    && t >= p.flat_time[0]
                {
                    let toe = leg.toe_tip.position(&clip.model, f);
                    out.max_slide = out.max_slide.max(horizontal(toe - r));
                }
                out.frames_checked += 1;
            }
        }
    }
    Ok(out)
}
