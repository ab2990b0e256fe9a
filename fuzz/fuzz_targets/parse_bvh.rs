//! Fuzzes the BVH parser with arbitrary bytes: it must return `Ok` or `Err`, never panic.
//! Whatever it accepts must also survive the writer and parse back to the same clip.

#![no_main]

use footfall::Error;
use footfall::offline::bvh::{parse_bvh, to_bvh_string};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Valid UTF-8 goes through unchanged; anything else through the lossy conversion.
    let text = String::from_utf8_lossy(data);
    let Ok(clip) = parse_bvh(&text, "<fuzz>") else {
        return;
    };
    let written = match to_bvh_string(&clip, 1.0) {
        Ok(s) => s,
        Err(Error::Unsupported(_)) => return,
        Err(e) => panic!("writer failed on a parsed clip: {e}"),
    };
    let again = parse_bvh(&written, "<written>")
        .unwrap_or_else(|e| panic!("written BVH does not parse: {e}\n{written}"));
    assert_eq!(
        again.skeleton, clip.skeleton,
        "skeleton changed:\n{written}"
    );
    assert_eq!(again.frame_time, clip.frame_time);
    assert_eq!(again.frames(), clip.frames());
    for f in 0..clip.frames() {
        for j in 0..clip.skeleton.joint_count() {
            // Lengths are written in the shortest form that reads back to the same f32.
            assert_eq!(
                again.local.translation(j, f),
                clip.local.translation(j, f),
                "translation of joint {j} in frame {f}"
            );
            // Rotations go through Euler angles: equal up to sign and rounding.
            let (a, b) = (again.local.rotation(j, f), clip.local.rotation(j, f));
            assert!(
                a.dot(b).abs() > 1.0 - 1e-3,
                "rotation of joint {j} in frame {f}: {b:?} became {a:?}\n{written}"
            );
        }
    }
});
