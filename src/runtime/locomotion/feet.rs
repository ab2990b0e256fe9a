//! Feet and pose: footstep prediction, stride retargeting, the pose in the world and IK.

use glam::{Quat, Vec3};

use super::library::{ClipSpan, Library};
use super::motion::facing_yaw;
use super::state::{Body, Foot, Playback, PoseBuffers};
use super::{Goal, Mode, Settings};
use crate::anim::rotation::yaw_quat;
use crate::anim::stride::{Footstep, TrajectorySample, flags as sflags, rebuild_footbase};
use crate::runtime::ground::Ground;
use crate::runtime::ik::solve_two_bone;
use crate::runtime::spring::{Decay, Inertializer, Spring};

/// The trajectory samples of `leg` at the two frames around a fractional time.
pub(super) struct Samples {
    pub(super) stride: usize,
    pub(super) sample: TrajectorySample,
    pub(super) stride1: usize,
    pub(super) sample1: TrajectorySample,
    pub(super) u: f32,
}

pub(super) fn read_sample(lib: &Library, leg: usize, g: usize) -> (usize, TrajectorySample) {
    let db = lib.db;
    let col = |c: usize| db.trajectory_column(c, leg)[g];
    (
        db.trajectory_strides(leg)[g] as usize,
        TrajectorySample {
            progression: col(0),
            offset: Vec3::new(col(1), col(2), col(3)),
            rotation_offset: col(4),
            flags: db.trajectory_flags(leg)[g] as u8,
        },
    )
}

pub(super) fn sample_at(lib: &Library, span: &ClipSpan, leg: usize, t: f32) -> Samples {
    let (g0, g1, u) = span.frames_at(t);
    let (stride, sample) = read_sample(lib, leg, g0);
    let (stride1, sample1) = read_sample(lib, leg, g1);
    Samples {
        stride,
        sample,
        stride1,
        sample1,
        u,
    }
}

pub(super) fn lerp_footstep(a: Footstep, b: Footstep, u: f32) -> Footstep {
    Footstep {
        position: a.position.lerp(b.position, u),
        yaw: crate::anim::stride::lerp_angle(a.yaw, b.yaw, u),
    }
}

pub(super) fn footstep(v: [zerocopy::little_endian::F32; 4]) -> Footstep {
    Footstep {
        position: Vec3::new(v[0].get(), v[1].get(), v[2].get()),
        yaw: v[3].get(),
    }
}

/// To the world from character space.
#[inline]
pub(super) fn to_world(body: &Body, facing: Quat, drop: f32, p: Vec3) -> Vec3 {
    body.position + Vec3::new(0.0, -drop, 0.0) + facing * p
}

/// Feet (prediction and retargeting), then pose and IK, for one character.
#[allow(clippy::too_many_arguments)]
pub(super) fn update_feet_and_pose(
    lib: &Library,
    settings: &Settings,
    dt: f32,
    ground: &dyn Ground,
    goal: &Goal,
    pb: &Playback,
    body: &mut Body,
    feet: &mut [Foot],
    pose: &mut PoseBuffers,
) {
    let clip = pb.clip as usize;
    let span = lib.clip_span(clip);
    let rig = &lib.skeletons[span.skeleton];
    let joints = rig.parents.len();
    // Without world joint positions, only the legs and their ancestors are posed.
    let order: &[usize] = if settings.joints {
        &rig.all
    } else {
        &rig.ik_joints
    };
    pose.joints = if settings.joints { joints } else { 0 };

    // Pose in character space.
    lib.pose_at(
        clip,
        &span,
        pb.time,
        &mut pose.rot,
        &mut pose.pos,
        &mut pose.rot_b,
        &mut pose.pos_b,
    );
    let root = lib.root_at(&span, pb.time);
    let inv = yaw_quat(-root.yaw);
    // FK into `world` (used as clip-space scratch), then character space into `cs`.
    for &j in order {
        match rig.parents[j] {
            Some(p) => {
                pose.global_rot[j] = pose.global_rot[p] * pose.rot[j];
                pose.world[j] = pose.world[p] + pose.global_rot[p] * pose.pos[j];
            }
            None => {
                pose.global_rot[j] = pose.rot[j];
                pose.world[j] = pose.pos[j];
            }
        }
    }
    let transitioned = body.transitioned;
    // Joints are matched by index, so a clip of a skeleton with other joints starts without
    // offsets.
    let same_skeleton = pose.skeleton == Some(rig.family);
    pose.skeleton = Some(rig.family);
    let decay = Decay::new(settings.blend_halflife, dt);
    for &j in order {
        let cs = inv * (pose.world[j] - root.position);
        let o = &mut pose.offsets[j];
        if transitioned {
            // Inertialization: the offset takes over the jump of every joint.
            if same_skeleton {
                o.value = pose.cs[j] - cs;
            } else {
                *o = Spring::default();
            }
        }
        o.decay(&decay);
        pose.cs[j] = cs + o.value;
    }
    let facing = yaw_quat(body.yaw.value);

    // The clip's own footbases (character space) and the retargeted targets.
    let mut need_drop = 0.0f32;
    let legs = feet.len();
    let char_yaw = body.yaw.value;
    let mut anim = [(Footstep::default(), Vec3::ZERO); 8];
    for (leg, foot) in feet.iter_mut().enumerate() {
        let samples = sample_at(lib, &span, leg, pb.time);
        let (stride, sample) = (samples.stride, samples.sample);
        let rec = lib.stride(stride);
        let rec1 = lib.stride(samples.stride1);
        let fb_clip = lerp_footstep(
            rebuild_footbase(&footstep(rec.prev), &footstep(rec.next), &sample),
            rebuild_footbase(&footstep(rec1.prev), &footstep(rec1.next), &samples.sample1),
            samples.u,
        );
        let chain = rig.chains[leg];
        let ankle_offset = pose.offsets[chain[2]].value;
        let fb_cs = Footstep {
            position: inv * (fb_clip.position - root.position) + ankle_offset,
            yaw: fb_clip.yaw - root.yaw,
        };
        let fb_anim = Footstep {
            position: to_world(body, facing, 0.0, fb_cs.position),
            yaw: char_yaw + fb_cs.yaw,
        };
        anim[leg] = (
            fb_anim,
            to_world(body, facing, 0.0, pose.cs[chain[2]]) - fb_anim.position,
        );
        let planted_prev = sample.flags & sflags::PLANTED_PREV != 0;
        let planted_next = sample.flags & sflags::PLANTED_NEXT != 0;
        let planted = planted_prev || planted_next;

        if settings.mode == Mode::Baseline {
            foot.out.target = fb_anim;
            foot.out.planted = planted;
            foot.out.next = fb_anim;
            foot.out.next_normal = Vec3::Y;
            continue;
        }

        if !foot.initialised {
            // Start from the clip's feet, put on the ground.
            let mut fb = fb_anim;
            if let Some(h) = ground.raycast_down(fb.position.x, fb.position.z, fb.position.y + 50.0)
            {
                fb.position.y = h.height;
                foot.normal.value = h.normal;
            } else {
                foot.normal.value = Vec3::Y;
            }
            foot.prev = fb;
            foot.next = fb;
            foot.stride = stride as u32;
            foot.height = Spring {
                value: fb.position.y,
                velocity: 0.0,
            };
            foot.was_planted_prev = planted_prev;
            foot.landed = planted_next;
            foot.lifted = false;
            foot.blend = Inertializer::default();
            foot.initialised = true;
            foot.out.footbase = fb;
        } else if transitioned {
            // Re-base on the new clip: the foot stays where it is in the world.
            let here = foot.out.footbase;
            if planted {
                // The new clip has this foot planted: it rests where it is, on the ground
                // (its height above the ground blends out).
                let p = here.position;
                let g = ground
                    .raycast_down(p.x, p.z, p.y + 50.0)
                    .map_or(p.y, |h| h.height);
                let rest = Footstep {
                    position: Vec3::new(p.x, g, p.z),
                    yaw: here.yaw,
                };
                if foot.lifted && !foot.landed {
                    // It lands as the clip changes: where it is now.
                    foot.event = Some((rest.position, Some(foot.predicted_at_liftoff), true));
                }
                if planted_prev {
                    foot.prev = rest;
                    foot.landed = false;
                } else {
                    foot.next = rest;
                    foot.landed = true;
                }
                foot.blend.offset = Vec3::new(0.0, p.y - g, 0.0);
                foot.blend.velocity = Vec3::ZERO;
            }
            foot.stride = stride as u32;
            foot.interrupted |= foot.lifted && !planted_prev;
            foot.was_planted_prev = planted_prev;
        } else if stride as u32 != foot.stride {
            // A new stride: the footstep it lands on is its new previous footstep.
            if !foot.landed {
                foot.event = Some((
                    foot.next.position,
                    foot.lifted.then_some(foot.predicted_at_liftoff),
                    foot.interrupted,
                ));
            }
            foot.prev = foot.next;
            foot.stride = stride as u32;
            foot.landed = false;
            foot.lifted = false;
        }

        // Footstep prediction.
        if !planted_next || !foot.landed {
            let to_stance = lib.distance_to(&span, pb.time, rec.end.get() as i64);
            let s_land = (body.s + body.scale_now * to_stance).min(goal.path.length());
            let at = goal.path.position(s_land) + body.offset.offset;
            let yaw = facing_yaw(goal, s_land, at, char_yaw);
            let end = footstep(rec.end_offset);
            let p = at + yaw_quat(yaw) * end.position;
            let mut next = Footstep {
                position: p,
                yaw: yaw + end.yaw,
            };
            if let Some(h) = ground.raycast_down(p.x, p.z, foot.height.value.max(p.y) + 50.0) {
                if foot.lifted || planted_prev {
                    // Damped while the prediction moves with the body.
                    foot.height.update(h.height, settings.ground_halflife, dt);
                    foot.normal.update(h.normal, settings.ground_halflife, dt);
                } else {
                    foot.height = Spring {
                        value: h.height,
                        velocity: 0.0,
                    };
                    foot.normal.value = h.normal;
                }
            }
            next.position.y = foot.height.value;
            if next.position.is_finite() && next.yaw.is_finite() {
                if foot.lifted && !planted_prev {
                    // In the air the goal moves at a bounded speed: a path change moves the
                    // landing gradually, never in a jump; after a transition the foot keeps
                    // the landing it was aimed at (the new clip's swing is retargeted to it).
                    let speed = if foot.interrupted {
                        settings.prediction_follow_speed_after_transition
                    } else {
                        settings.prediction_follow_speed
                    };
                    let step = speed * dt;
                    let d = next.position - foot.next.position;
                    let h = Vec3::new(d.x, 0.0, d.z);
                    let h = if h.length() > step {
                        h.normalize() * step
                    } else {
                        h
                    };
                    next.position = Vec3::new(
                        foot.next.position.x + h.x,
                        next.position.y,
                        foot.next.position.z + h.z,
                    );
                }
                foot.next = next;
            }
        }
        if foot.was_planted_prev && !planted_prev {
            foot.lifted = true;
            foot.interrupted = false;
            foot.predicted_at_liftoff = foot.next.position;
        }
        foot.was_planted_prev = planted_prev;
        if planted_next && !foot.landed {
            foot.landed = true;
            foot.event = Some((
                foot.next.position,
                foot.lifted.then_some(foot.predicted_at_liftoff),
                foot.interrupted,
            ));
        }

        // Stride retargeting.
        foot.blend.update(settings.blend_halflife, dt);
        let retarget = |s: &TrajectorySample| -> Footstep {
            if s.flags & sflags::PLANTED_PREV != 0 {
                return foot.prev;
            }
            if s.flags & sflags::PLANTED_NEXT != 0 {
                return foot.next;
            }
            let mut s = *s;
            let clip_len = rec.length.get();
            if rec.flags.get() as u8 & sflags::STATIONARY == 0 && clip_len > 0.05 {
                let d = foot.next.position - foot.prev.position;
                let ratio = (Vec3::new(d.x, 0.0, d.z).length() / clip_len).clamp(0.25, 2.0);
                let gain = if ratio > 1.0 {
                    settings.step_height_increase
                } else {
                    settings.step_height_decrease
                };
                s.offset.y *= 1.0 + (ratio - 1.0) * gain;
            }
            let mut fb = rebuild_footbase(&foot.prev, &foot.next, &s);
            if let Some(h) = ground.raycast_down(fb.position.x, fb.position.z, fb.position.y + 50.0)
            {
                fb.position.y = fb.position.y.max(h.height);
            }
            fb
        };
        // The footbase at both neighbouring frames, blended: the next frame's sample is in
        // the same stride, or starts the next one on the footstep this one lands on.
        let fb0 = retarget(&sample);
        let fb1 = if samples.stride1 == stride {
            retarget(&samples.sample1)
        } else if samples.sample1.flags & sflags::PLANTED_PREV != 0 {
            foot.next
        } else {
            fb0
        };
        let mut target = if planted && fb0 == fb1 {
            fb0
        } else {
            lerp_footstep(fb0, fb1, samples.u)
        };
        if transitioned && !planted {
            // Swinging through a transition: blend from where the foot is.
            let here = foot.out.footbase.position;
            foot.blend.offset = here - target.position;
            foot.blend.velocity = Vec3::ZERO;
        }
        if planted {
            target.position.y += foot.blend.offset.y;
        } else {
            target.position += foot.blend.offset;
        }
        foot.out.target = target;
        // Planted when both neighbouring frames rest on the same footstep (then the target
        // is exactly the locked footstep).
        foot.out.planted = planted && fb0 == fb1;
        foot.out.next = foot.next;
        foot.out.next_normal = foot.normal.value.normalize_or(Vec3::Y);

        // How far the pelvis must drop for this target to be reachable.
        let (hip, knee, ankle) = (
            to_world(body, facing, 0.0, pose.cs[chain[0]]),
            to_world(body, facing, 0.0, pose.cs[chain[1]]),
            to_world(body, facing, 0.0, pose.cs[chain[2]]),
        );
        let reach = ((knee - hip).length() + (ankle - knee).length()) * 0.995;
        let (fb_anim, off) = anim[leg];
        let a_target = target.position + yaw_quat(target.yaw - fb_anim.yaw) * off;
        let h = Vec3::new(a_target.x - hip.x, 0.0, a_target.z - hip.z).length();
        if h < reach {
            let top = a_target.y + (reach * reach - h * h).sqrt();
            need_drop = need_drop.max(hip.y - top);
        }
    }

    let retarget = settings.mode == Mode::Retargeted;
    let need = if retarget {
        need_drop.clamp(0.0, 0.5)
    } else {
        0.0
    };
    body.drop.update(need, settings.blend_halflife, dt);
    if !body.drop.value.is_finite() {
        body.drop = Spring::default();
    }
    let drop = body.drop.value.max(need);
    for &j in order {
        pose.world[j] = to_world(body, facing, drop, pose.cs[j]);
    }
    for (leg, foot) in feet.iter_mut().enumerate().take(legs) {
        let (fb_anim, off) = anim[leg];
        if !retarget {
            let mut fb = fb_anim;
            fb.position.y -= drop;
            foot.out.footbase = fb;
            continue;
        }
        let chain = rig.chains[leg];
        let target = foot.out.target;
        let turn = yaw_quat(target.yaw - fb_anim.yaw);
        let a_target = target.position + turn * off;
        let (h, k, a) = (
            pose.world[chain[0]],
            pose.world[chain[1]],
            pose.world[chain[2]],
        );
        let forward = yaw_quat(char_yaw) * Vec3::Z;
        let sol = solve_two_bone(h, k, a, a_target, forward);
        // Joints below the ankle follow it, turned with the foot.
        for &j in &rig.below_ankle[leg] {
            pose.world[j] = sol.ankle + turn * (pose.world[j] - a);
        }
        pose.world[chain[1]] = sol.knee;
        pose.world[chain[2]] = sol.ankle;
        foot.out.footbase = Footstep {
            position: sol.ankle - turn * off,
            yaw: target.yaw,
        };
    }
    body.transitioned = false;
    body.fresh = false;
}
