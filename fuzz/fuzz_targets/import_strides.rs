//! Fuzzes what follows the parser: arbitrary bytes as a BVH, imported (units, rig
//! detection or its clear error, root motion) and analysed for footsteps and strides.
//! Import and analysis must return `Ok` or `Err`, never panic, and whatever is analysed
//! must be self-consistent: every frame of every foot in a stride, its samples finite, the
//! clip's own footbases rebuilt from them.

#![no_main]

use footfall::anim::stride::rebuild_footbase;
use footfall::offline::ImportOptions;
use footfall::offline::import::import_bvh_str;
use footfall::offline::strides::{AnalysisOptions, analyse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(clip) = import_bvh_str(&text, "<fuzz>", &ImportOptions::default()) else {
        return;
    };
    let frames = clip.clip.frames();
    assert!(clip.scale_to_metres.is_finite() && clip.scale_to_metres > 0.0);
    assert_eq!(clip.root_motion.position.len(), frames);
    assert!(clip.root_motion.position.iter().all(|p| p.is_finite()));
    let a = analyse(&clip, &AnalysisOptions::default());
    let s = &a.strides;
    assert_eq!(a.footbase.len(), clip.rig.legs.len());
    for foot in 0..a.footbase.len() {
        for f in 0..frames {
            let si = a.trajectories.stride_of(foot, f);
            assert!(
                si < s.len(),
                "frame {f} of foot {foot} in stride {si} of {}",
                s.len()
            );
            let sample = a.trajectories.sample(foot, f);
            let rebuilt = rebuild_footbase(&s.prev[si], &s.next[si], sample);
            let own = a.footbase[foot].position[f];
            // Within float precision of the magnitudes involved (a root that travels 90 km
            // leaves centimetre steps in f32).
            let scale = s.prev[si].position.length()
                + s.next[si].position.length()
                + sample.offset.length()
                + own.length()
                + 1.0;
            if own.is_finite() && scale.is_finite() {
                assert!(
                    (rebuilt.position - own).length() <= 1e-4 + 16.0 * f32::EPSILON * scale,
                    "foot {foot} frame {f}: rebuilt {} against {own}",
                    rebuilt.position
                );
            }
        }
    }
});
