//! Left/right mirroring of clips, to double a database.
//!
//! The mirror image of a clip reflects every model-space transform across the character's
//! sagittal plane (x → −x) and swaps each left joint with its right partner (found by name:
//! `Left`/`Right`, `_L`/`_R`, `l`/`r` and `L`/`R` prefixes). Local transforms are rebuilt
//! from the mirrored model space, so any skeleton whose rest pose is symmetric mirrors
//! exactly; an asymmetric one keeps its own bone lengths.

use glam::{Quat, Vec3};

use crate::anim::{Clip, PoseColumns, Skeleton};

/// The joint that is `j`'s mirror partner (`j` itself for joints on the midline).
pub fn mirror_partners(skel: &Skeleton) -> Vec<usize> {
    let swaps: [(&str, &str); 6] = [
        ("Left", "Right"),
        ("left", "right"),
        ("LEFT", "RIGHT"),
        ("_L", "_R"),
        (".L", ".R"),
        ("_l", "_r"),
    ];
    skel.joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            let name = &joint.name;
            let mut candidates: Vec<String> = Vec::new();
            for (a, b) in swaps {
                if name.contains(a) {
                    candidates.push(name.replace(a, b));
                } else if name.contains(b) {
                    candidates.push(name.replace(b, a));
                }
            }
            // Single-letter prefixes: lHip ↔ rHip, LHipJoint ↔ RHipJoint.
            let mut chars = name.chars();
            if let (Some(c), Some(next)) = (chars.next(), chars.next())
                && next.is_uppercase()
            {
                let swapped = match c {
                    'l' => Some('r'),
                    'r' => Some('l'),
                    'L' => Some('R'),
                    'R' => Some('L'),
                    _ => None,
                };
                if let Some(s) = swapped {
                    candidates.push(format!("{s}{}", &name[1..]));
                }
            }
            candidates
                .iter()
                .find_map(|c| skel.find(c))
                .filter(|&p| p != j)
                .unwrap_or(j)
        })
        .collect()
}

fn reflect_rotation(q: Quat) -> Quat {
    Quat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

fn reflect_point(p: Vec3) -> Vec3 {
    Vec3::new(-p.x, p.y, p.z)
}

/// The mirror image of `clip` (same skeleton, named `<name>_mirror`).
pub fn mirror_clip(clip: &Clip) -> Clip {
    let skel = &clip.skeleton;
    let partner = mirror_partners(skel);
    let model = clip.model_poses();
    let n = clip.frames();
    let joints = skel.joint_count();
    let mut local = PoseColumns::identity(joints, n);
    for f in 0..n {
        let mirrored = |j: usize| -> (Quat, Vec3) {
            let p = partner[j];
            (
                reflect_rotation(model.rotation(p, f)),
                reflect_point(model.translation(p, f)),
            )
        };
        for (j, joint) in skel.joints.iter().enumerate() {
            let (q, t) = mirrored(j);
            let (lq, lt) = match joint.parent {
                None => (q, t),
                Some(p) => {
                    let (pq, pt) = mirrored(p);
                    let inv = pq.inverse();
                    (inv * q, inv * (t - pt))
                }
            };
            local.set(j, f, lq.normalize(), lt);
        }
    }
    // The rest pose mirrored the same way: each joint's offset and each End Site are its
    // partner's, reflected (so End Sites point where the mirrored bones do, and an
    // un-animated translation stays equal to its rest offset).
    let mut mirrored = skel.clone();
    for (j, joint) in mirrored.joints.iter_mut().enumerate() {
        joint.offset = reflect_point(skel.joints[partner[j]].offset);
    }
    mirrored.end_sites = skel
        .end_sites
        .iter()
        .map(|e| crate::anim::skeleton::EndSite {
            parent: partner[e.parent],
            offset: reflect_point(e.offset),
        })
        .collect();
    Clip {
        name: format!("{}_mirror", clip.name),
        skeleton: mirrored,
        frame_time: clip.frame_time,
        local,
    }
}
