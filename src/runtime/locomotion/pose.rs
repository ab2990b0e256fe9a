//! The pose phase: the clip's frame decoded into character space, a transition blended in
//! rotation space (every joint's local rotation and translation carries a decaying offset,
//! so the skeleton stays rigid: bones keep their lengths), and forward kinematics.

use glam::{Quat, Vec3};

use super::data::{ClipSpan, LocomotionData, RootSample, SkeletonRig};
use super::state::PoseBuffers;
use crate::anim::fk::pose_to_model;
use crate::anim::rotation::yaw_quat;
use crate::runtime::spring::{Decay, Spring};

/// A transition's pose offset is at rest (exactly zero) once within this of it: 0.1 mm of
/// translation, 0.1 mrad of rotation (0.1 mm a metre from the joint), too little to see. A
/// character stops blending when every offset is at rest; decaying to a tenth of a
/// micrometre (the springs' own rest) had kept 61 % of a crowd's characters blending, each
/// at three times the cost of a pose that is not.
const OFFSET_AT_REST: f32 = 1e-4;
/// ... and barely moving: 1 mm/s, 1 mrad/s.
const OFFSET_VELOCITY_AT_REST: f32 = 1e-3;

/// The rotation taking `to` to `from`, as a scaled axis-angle vector (the shortest way).
#[inline]
fn rotation_offset(from: Quat, to: Quat) -> Vec3 {
    let mut d = from * to.inverse();
    if d.w < 0.0 {
        d = -d;
    }
    let v = d.to_scaled_axis();
    if v.is_finite() { v } else { Vec3::ZERO }
}

/// Decodes the clip's frame at `time` into `rot[0]`/`pos[0]` (`rot[1]`/`pos[1]` are
/// scratch), with the root joints in character space; returns the clip's root there.
fn local_pose(
    lib: &LocomotionData,
    span: &ClipSpan,
    clip: usize,
    time: f32,
    rig: &SkeletonRig,
    rot: [&mut [Quat]; 2],
    pos: [&mut [Vec3]; 2],
) -> RootSample {
    let [rot, rot_b] = rot;
    let [pos, pos_b] = pos;
    let root = lib.root_at(span, time);
    let inv = yaw_quat(-root.yaw);
    lib.pose_at(clip, span, time, &rig.roots, rot, pos, rot_b, pos_b);
    for &j in &rig.roots {
        rot[j] = inv * rot[j];
        pos[j] = inv * (pos[j] - root.position);
    }
    // A reference root above an animated hips joint (a capture-space origin, metres from the
    // body) is put at the character's own root: its animated children take over its
    // transform, so every other joint stays where it was.
    for (r, children) in &rig.reference_roots {
        let (rr, rp) = (rot[*r], pos[*r]);
        for &c in children {
            pos[c] = rp + rr * pos[c];
            rot[c] = rr * rot[c];
        }
        rot[*r] = Quat::IDENTITY;
        pos[*r] = Vec3::ZERO;
    }
    root
}

/// The pose phase for one character: decodes the frame at `time` of `clip`, with the root
/// joint in character space. On a transition (`transitioned`) offsets take over the
/// difference to the last frame's pose, within one skeleton family (another family starts
/// without them): for joints with rest-length bones, in their local rotations (so the bones
/// stay rigid); for joints whose translation is animated (the root, a hips joint below a
/// ground-level root), in character space, rotation and position, so a far-away parent
/// cannot swing them. The offsets decay by `decay`; FK over `order` fills
/// `pose.global_rot`/`pose.cs`. While offsets remain, `pose.cs_clip` holds the positions
/// without them (where the clip's footbases belong). Returns the clip's root at `time`.
#[allow(clippy::too_many_arguments)]
pub(super) fn sample_pose(
    lib: &LocomotionData,
    span: &ClipSpan,
    clip: usize,
    time: f32,
    rig: &SkeletonRig,
    order: &[usize],
    transitioned: bool,
    decay: &Decay,
    pose: &mut PoseBuffers,
) -> RootSample {
    let root = local_pose(
        lib,
        span,
        clip,
        time,
        rig,
        [&mut pose.clip_rot, &mut pose.scratch_rot],
        [&mut pose.clip_pos, &mut pose.scratch_pos],
    );
    pose.before_time = None;
    let old = pose.skeleton;
    let same_family = old.is_some_and(|o| lib.skeletons[o].family == rig.family);
    pose.skeleton = Some(span.skeleton);
    if !same_family {
        // Joints are matched by index: another skeleton starts without offsets.
        pose.clear_offsets();
    }
    // The last frame's pose moves to `prev_*`; the one before it is left in `rot`,
    // `global_rot` and `cs` until they are written below.
    std::mem::swap(&mut pose.rot, &mut pose.prev_rot);
    std::mem::swap(&mut pose.global_rot, &mut pose.prev_global_rot);
    std::mem::swap(&mut pose.cs, &mut pose.prev_cs);
    let extrapolate = pose.history >= 2;
    pose.history = (pose.history + 1).min(2);
    if !(pose.blending || transitioned && same_family) {
        for &j in order {
            pose.rot[j] = pose.clip_rot[j];
        }
        pose_to_model(
            &rig.parents,
            order,
            &pose.clip_rot,
            &pose.clip_pos,
            &mut pose.global_rot,
            &mut pose.cs,
        );
        return root;
    }
    // The clip's own pose in character space (rotations in `scratch_rot`).
    pose_to_model(
        &rig.parents,
        order,
        &pose.clip_rot,
        &pose.clip_pos,
        &mut pose.scratch_rot,
        &mut pose.cs_clip,
    );
    if transitioned && same_family {
        // Inertialization: the offsets take over from where the last pose would be now
        // had the clip not changed (the last frame moved on by its own last step), so no
        // joint stops for a frame at the transition, and with the velocity that takes the
        // new clip's frame one step earlier to the last pose, so every joint goes on at
        // the speed it had. Between two skeletons of the family the old rotations are
        // first expressed in the new skeleton's joint frames.
        let dt = decay.dt();
        let step = dt * span.fps;
        let with_velocity = extrapolate && step > 0.0 && step.is_finite();
        pose.before_time = with_velocity.then_some((time - step).max(0.0));
        if with_velocity {
            local_pose(
                lib,
                span,
                clip,
                (time - step).max(0.0),
                rig,
                [&mut pose.before_rot, &mut pose.before_global_rot],
                [&mut pose.before_pos, &mut pose.before_cs],
            );
            pose_to_model(
                &rig.parents,
                order,
                &pose.before_rot,
                &pose.before_pos,
                &mut pose.before_global_rot,
                &mut pose.before_cs,
            );
        }
        // Offsets from their value now and one frame earlier: they start now (they decay
        // from the next frame on).
        let start = |now: Vec3, before: Vec3| -> Spring<Vec3> {
            let velocity = (now - before) / dt;
            if with_velocity && velocity.is_finite() {
                Spring {
                    value: now,
                    velocity,
                }
            } else {
                Spring {
                    value: now,
                    velocity: Vec3::ZERO,
                }
            }
        };
        let other = old.filter(|&o| o != span.skeleton);
        for &j in order {
            let up = rig.parents[j].map_or(Quat::IDENTITY, |p| pose.align[p]);
            pose.align[j] = match other {
                Some(o) => rig.alignment(o, j),
                None => Quat::IDENTITY,
            };
            let f = pose.align[j];
            let (last, before, to, to_before) = if rig.translated[j] {
                (
                    pose.prev_global_rot[j] * f,
                    pose.global_rot[j] * f,
                    pose.scratch_rot[j],
                    pose.before_global_rot[j],
                )
            } else {
                (
                    up.inverse() * pose.prev_rot[j] * f,
                    up.inverse() * pose.rot[j] * f,
                    pose.clip_rot[j],
                    pose.before_rot[j],
                )
            };
            let from = if extrapolate {
                (last * before.inverse() * last).normalize()
            } else {
                last
            };
            // The offset's angular velocity from the turn between its rotation one frame
            // earlier and now (not from a difference of axis-angle vectors, which jumps
            // for large offsets).
            let now = rotation_offset(from, to);
            let turn = rotation_offset(from * to.inverse(), last * to_before.inverse());
            pose.rot_offsets[j] = start(now, now - turn);
            pose.pos_offsets[j] = if !rig.translated[j] {
                Spring::default()
            } else if extrapolate {
                start(
                    2.0 * pose.prev_cs[j] - pose.cs[j] - pose.cs_clip[j],
                    pose.prev_cs[j] - pose.before_cs[j],
                )
            } else {
                start(pose.prev_cs[j] - pose.cs_clip[j], Vec3::ZERO)
            };
        }
    }
    let mut active = false;
    for &j in order {
        let (r, p) = (&mut pose.rot_offsets[j], &mut pose.pos_offsets[j]);
        if !(transitioned && same_family) {
            r.decay_to_rest(decay, OFFSET_AT_REST, OFFSET_VELOCITY_AT_REST);
            p.decay_to_rest(decay, OFFSET_AT_REST, OFFSET_VELOCITY_AT_REST);
        }
        active |= r.value != Vec3::ZERO || p.value != Vec3::ZERO;
        let offset = |q: Quat| {
            if r.value == Vec3::ZERO {
                q
            } else {
                (Quat::from_scaled_axis(r.value) * q).normalize()
            }
        };
        match rig.parents[j] {
            Some(parent) if !rig.translated[j] => {
                pose.rot[j] = offset(pose.clip_rot[j]);
                pose.global_rot[j] = pose.global_rot[parent] * pose.rot[j];
                pose.cs[j] = pose.cs[parent] + pose.global_rot[parent] * pose.clip_pos[j];
            }
            parent => {
                pose.global_rot[j] = offset(pose.scratch_rot[j]);
                pose.cs[j] = pose.cs_clip[j] + p.value;
                pose.rot[j] = match parent {
                    Some(parent) => pose.global_rot[parent].inverse() * pose.global_rot[j],
                    None => pose.global_rot[j],
                };
            }
        }
    }
    // A controller foot (not under its knee) blends in character space while its knee
    // turns by local offsets, which pulls the two apart: it is put back at the clip's own
    // distance from the knee, in the blended direction, with every joint below it.
    if active {
        for (leg, &[_, knee, ankle]) in rig.chains.iter().enumerate() {
            if !rig.controllers[leg] {
                continue;
            }
            let want = pose.cs_clip[ankle].distance(pose.cs_clip[knee]);
            let d = pose.cs[ankle] - pose.cs[knee];
            let len = d.length();
            if len > 1e-6 && want.is_finite() {
                let shift = d * (want / len - 1.0);
                pose.cs[ankle] += shift;
                for &j in &rig.below_ankle[leg] {
                    pose.cs[j] += shift;
                }
            }
        }
    }
    pose.blending = active;
    root
}

/// Where the legs' joints are in the clip's own pose (without transition offsets).
#[inline]
pub(super) fn clip_position(pose: &PoseBuffers, j: usize) -> Vec3 {
    if pose.blending {
        pose.cs_clip[j]
    } else {
        pose.cs[j]
    }
}

#[cfg(all(test, feature = "offline"))]
mod tests {
    use super::*;
    use crate::db::Database;
    use crate::offline::bake::{BakeConfig, bake_to_bytes};

    /// A transition between a LAFAN1 take and its mirror image (the same joints, every rest
    /// offset reflected, so other joint frames) starts where the pose was going: every joint
    /// within 5 % of the jump (and 1 mm) of the last pose moved on by its last step. Taking
    /// the offsets in the joints' own frames without aligning them folded the body over.
    #[test]
    fn a_transition_to_a_mirror_image_starts_where_the_pose_was_going() {
        let take = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/corpus/lafan1/walk4_subject1.bvh");
        let config = BakeConfig {
            mirror: true,
            ..Default::default()
        };
        let (bytes, _) = bake_to_bytes(&[take], &config, &|| {}).unwrap();
        let db = std::sync::Arc::new(Database::from_bytes(&bytes).unwrap());
        let lib = LocomotionData::new(db.clone()).unwrap();
        let (a, b) = (0, 1);
        let (sa, sb) = (lib.clip_span(a), lib.clip_span(b));
        assert_ne!(sa.skeleton, sb.skeleton, "the mirror has its own skeleton");
        let rig_a = &lib.skeletons[sa.skeleton];
        let rig_b = &lib.skeletons[sb.skeleton];
        assert_eq!(rig_a.family, rig_b.family);
        let mut pose = PoseBuffers::new(lib.max_joints());
        let decay = Decay::new(0.08, 1.0 / 60.0);
        let (mut total_ours, mut total_clips) = (0.0f32, 0.0f32);
        for (from, to) in [(300.0, 300.0), (1000.0, 1400.0), (2200.0, 900.0)] {
            pose.skeleton = None;
            pose.clear_offsets();
            for k in 0..3 {
                let t = from + 0.5 * k as f32;
                sample_pose(&lib, &sa, a, t, rig_a, &rig_a.all, false, &decay, &mut pose);
            }
            let n = rig_a.all.len();
            let expected: Vec<Vec3> = (0..n).map(|j| 2.0 * pose.cs[j] - pose.prev_cs[j]).collect();
            let old_step: Vec<Vec3> = (0..n).map(|j| pose.cs[j] - pose.prev_cs[j]).collect();
            sample_pose(&lib, &sb, b, to, rig_b, &rig_b.all, true, &decay, &mut pose);
            for (j, want) in expected.iter().enumerate() {
                let jump = (pose.cs_clip[j] - *want).length();
                let off = (pose.cs[j] - *want).length();
                assert!(
                    off <= 0.05 * jump + 1e-3,
                    "{from}→{to}: joint {j} starts {off} m from where it was going (the clip is {jump} m away)"
                );
            }
            // And goes on at about the speed it had: its next step is nearer the old one
            // than the new clip's own step is (summed over the transitions: at a mirror
            // image's far-off pose the offset's own decay weighs in).
            let at_transition: Vec<Vec3> = pose.cs[..n].to_vec();
            let clip_at_transition: Vec<Vec3> = pose.cs_clip[..n].to_vec();
            sample_pose(
                &lib,
                &sb,
                b,
                to + 0.5,
                rig_b,
                &rig_b.all,
                false,
                &decay,
                &mut pose,
            );
            let (mut ours, mut clips) = (0.0f32, 0.0f32);
            for j in 0..n {
                ours += (pose.cs[j] - at_transition[j] - old_step[j]).length();
                clips += (pose.cs_clip[j] - clip_at_transition[j] - old_step[j]).length();
            }
            total_ours += ours;
            total_clips += clips;
        }
        assert!(
            total_ours < 0.8 * total_clips,
            "the pose changes speed by {total_ours} m/frame (summed over joints) at the transitions, the clips by {total_clips}"
        );
    }
}
