//! One character's frame after playback and matching, as a sequence of phases over a small
//! frame context: pose (decode, blend, FK), per foot its state, prediction and retargeting,
//! then the ankle goals, the pelvis, the pose in the world, IK and the sole points.

use super::data::LocomotionData;
use super::feet::{FrameCtx, LegFrame, foot_state, frame_step, predict, read_leg, retarget};
use super::legs::{AnkleGoal, ankle_goal, pelvis_drop, place_pose, sole_points, solve_leg};
use super::pose::sample_pose;
use super::state::{Body, Foot, Playback, PoseBuffers};
use super::{Goal, Mode, Settings};
use crate::anim::rotation::yaw_quat;
use crate::runtime::ground::Ground;
use crate::runtime::spring::{Decay, Spring};

/// The most legs a character has.
const MAX_LEGS: usize = 8;

/// Pose, feet and IK of one character for this frame.
#[allow(clippy::too_many_arguments)]
pub(super) fn update_character(
    lib: &LocomotionData,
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
    // Without world joint positions, only the legs and their ancestors are posed.
    let order: &[usize] = if settings.joints {
        &rig.all
    } else {
        &rig.ik_joints
    };
    pose.joints = if settings.joints {
        rig.parents.len()
    } else {
        0
    };
    let decay = Decay::new(settings.blend_halflife, dt);
    let root = sample_pose(
        lib,
        &span,
        clip,
        pb.time,
        rig,
        order,
        body.transitioned,
        &decay,
        pose,
    );
    let ctx = FrameCtx {
        lib,
        settings,
        dt,
        ground,
        goal,
        pb,
        span,
        rig,
        root,
        yaw: body.yaw.value,
        facing: yaw_quat(body.yaw.value),
        transitioned: body.transitioned,
        decay,
    };
    let retargeted = settings.mode == Mode::Retargeted;
    let legs = feet.len().min(MAX_LEGS);
    let mut frames = [LegFrame::default(); MAX_LEGS];
    for (leg, foot) in feet.iter_mut().enumerate().take(legs) {
        let frame = read_leg(&ctx, body, pose, leg);
        if retargeted {
            foot_state(&ctx, body, &frame, foot);
            predict(&ctx, body, leg, &frame, foot);
            retarget(&ctx, leg, &frame, foot);
        } else {
            foot.out.target = frame.anim;
            foot.out.planted = frame.planted();
            foot.out.next = frame.anim;
            foot.out.next_normal = glam::Vec3::Y;
        }
        frames[leg] = frame;
    }

    let mut goals = [AnkleGoal::default(); MAX_LEGS];
    let drop = if retargeted {
        for (leg, foot) in feet.iter_mut().enumerate().take(legs) {
            goals[leg] = ankle_goal(&ctx, body, pose, leg, &frames[leg], foot);
        }
        let need = pelvis_drop(&ctx, body, pose, &goals[..legs]);
        body.drop.update(need, 0.5 * settings.blend_halflife, dt);
        if !body.drop.value.is_finite() {
            body.drop = Spring::default();
        }
        body.drop.value
    } else {
        0.0
    };
    place_pose(&ctx, body, pose, order, drop);
    for (leg, foot) in feet.iter_mut().enumerate().take(legs) {
        let footbase = if retargeted {
            solve_leg(&ctx, pose, leg, &goals[leg], foot)
        } else {
            frames[leg].anim
        };
        let short = pose.world[rig.chains[leg][2]] - goals[leg].position;
        foot.short = if retargeted && short.is_finite() {
            short
        } else {
            glam::Vec3::ZERO
        };
        foot.step = frame_step(foot.out.footbase.position, footbase.position);
        foot.out.footbase = footbase;
        foot.out.soles = sole_points(&ctx, pose, leg);
    }
    body.transitioned = false;
    body.fresh = false;
}
