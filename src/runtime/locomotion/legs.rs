//! The leg phases: where each ankle must go for its footbase target with the whole foot on
//! or above the ground (the foot tilted to the ground under it), how far the pelvis must
//! come down so every target is in reach, the pose placed in the world, two-bone IK, and
//! the sole points of the posed feet.

use glam::{Quat, Vec3};

use super::feet::{FrameCtx, LegFrame};
use super::state::{Body, Foot, PoseBuffers};
use crate::anim::rotation::yaw_quat;
use crate::anim::stride::Footstep;
use crate::runtime::ik::solve_two_bone;
use crate::runtime::spring::Spring;

/// The most a foot is tilted to the ground under it, radians.
const MAX_TILT: f32 = 0.5;

/// Where one ankle goes and how the foot below it turns.
#[derive(Clone, Copy, Default)]
pub(super) struct AnkleGoal {
    /// The ankle target (world).
    pub(super) position: Vec3,
    /// The rotation of the foot (the ankle and every joint below it) relative to the
    /// animated pose, world space.
    pub(super) turn: Quat,
}

/// The world position of joint `j` of the animated pose (no pelvis drop).
#[inline]
fn animated(ctx: &FrameCtx, body: &Body, pose: &PoseBuffers, j: usize) -> Vec3 {
    ctx.to_world(body, 0.0, pose.cs[j])
}

/// The ankle goal of one leg: the footbase target plus the animated ankle offset, turned
/// with the target's yaw and tilted to the ground; then raised so no sole point is below
/// the ground (and a planted foot's lowest sole point is on it).
pub(super) fn ankle_goal(
    ctx: &FrameCtx,
    body: &Body,
    pose: &PoseBuffers,
    leg: usize,
    frame: &LegFrame,
    foot: &mut Foot,
) -> AnkleGoal {
    let target = foot.out.target;
    let yaw_turn = yaw_quat(target.yaw - frame.anim.yaw);
    // The ground's slope under the foot, damped, limited.
    let n = ctx
        .ground
        .raycast_down(
            target.position.x,
            target.position.z,
            target.position.y + 50.0,
        )
        .map_or(Vec3::Y, |h| h.normal);
    if !foot.tilt.value.is_finite() || foot.tilt.value == Vec3::ZERO {
        foot.tilt = Spring {
            value: n,
            velocity: Vec3::ZERO,
        };
    } else {
        foot.tilt.update(n, ctx.settings.ground_halflife, ctx.dt);
    }
    // Limited to MAX_TILT from the vertical (the horizontal part shortened, no trigonometry).
    let mut normal = foot.tilt.value.normalize_or(Vec3::Y);
    let (cos_max, sin_max) = (MAX_TILT.cos(), MAX_TILT.sin());
    if normal.y < cos_max {
        let h = Vec3::new(normal.x, 0.0, normal.z).normalize_or(Vec3::X);
        normal = h * sin_max + Vec3::Y * cos_max;
    }
    let tilt = Quat::from_rotation_arc(Vec3::Y, normal);
    let turn = tilt * yaw_turn;
    let ankle = ctx.rig.chains[leg][2];
    let a_anim = animated(ctx, body, pose, ankle);
    let mut position = target.position + turn * frame.ankle_offset;
    // Where the foot's points land with the ankle there.
    let point = |j: usize, offset: Vec3| -> Vec3 {
        let local =
            animated(ctx, body, pose, j) - a_anim + ctx.facing * (pose.global_rot[j] * offset);
        position + turn * local
    };
    let clearance = |p: Vec3| ctx.ground_under(p).map_or(f32::INFINITY, |g| p.y - g);
    let soles = ctx.rig.soles[leg];
    let sole =
        clearance(point(soles[0].0, soles[0].1)).min(clearance(point(soles[1].0, soles[1].1)));
    // A planted foot stands on the ground; a swinging one is only kept above it.
    let lift = if foot.out.planted {
        -sole
    } else {
        (-sole).max(0.0)
    };
    if lift.is_finite() {
        position.y += lift;
    }
    AnkleGoal { position, turn }
}

/// How far the pelvis must come down for every ankle goal to be in reach (never more than
/// the legs are long).
pub(super) fn pelvis_drop(
    ctx: &FrameCtx,
    body: &Body,
    pose: &PoseBuffers,
    goals: &[AnkleGoal],
) -> f32 {
    let mut need = 0.0f32;
    let mut longest = 0.0f32;
    for (leg, g) in goals.iter().enumerate() {
        let [h, k, a] = ctx.rig.chains[leg].map(|j| animated(ctx, body, pose, j));
        let length = (k - h).length() + (a - k).length();
        longest = longest.max(length);
        let reach = length * 0.995;
        let d = Vec3::new(g.position.x - h.x, 0.0, g.position.z - h.z).length();
        if d < reach {
            let top = g.position.y + (reach * reach - d * d).sqrt();
            need = need.max(h.y - top);
        }
    }
    if need.is_finite() {
        need.clamp(0.0, 0.6 * longest)
    } else {
        0.0
    }
}

/// Places the pose in the world (`drop`: the pelvis lowered by it) over `order`.
pub(super) fn place_pose(
    ctx: &FrameCtx,
    body: &Body,
    pose: &mut PoseBuffers,
    order: &[usize],
    drop: f32,
) {
    for &j in order {
        pose.world[j] = ctx.to_world(body, drop, pose.cs[j]);
        pose.world_rot[j] = ctx.facing * pose.global_rot[j];
    }
}

/// Two-bone IK of one leg to its goal: the hip and knee turn, the foot below the ankle
/// moves rigidly with the ankle and turns by the goal's rotation. Returns the footbase
/// after IK (the target moved by however far the ankle fell short).
pub(super) fn solve_leg(
    ctx: &FrameCtx,
    pose: &mut PoseBuffers,
    leg: usize,
    goal: &AnkleGoal,
    target: Footstep,
) -> Footstep {
    let [hip, knee, ankle] = ctx.rig.chains[leg];
    let (h, k, a) = (pose.world[hip], pose.world[knee], pose.world[ankle]);
    let forward = ctx.facing * Vec3::Z;
    let sol = solve_two_bone(h, k, a, goal.position, forward);
    pose.world_rot[hip] = sol.hip_delta * pose.world_rot[hip];
    pose.world_rot[knee] = sol.knee_delta * sol.hip_delta * pose.world_rot[knee];
    pose.world[knee] = sol.knee;
    pose.world[ankle] = sol.ankle;
    pose.world_rot[ankle] = goal.turn * pose.world_rot[ankle];
    for &j in &ctx.rig.below_ankle[leg] {
        pose.world[j] = sol.ankle + goal.turn * (pose.world[j] - a);
        pose.world_rot[j] = goal.turn * pose.world_rot[j];
    }
    Footstep {
        position: target.position + (sol.ankle - goal.position),
        yaw: target.yaw,
    }
}

/// The heel and toe sole points of leg `leg` in the posed skeleton (world).
pub(super) fn sole_points(ctx: &FrameCtx, pose: &PoseBuffers, leg: usize) -> [Vec3; 2] {
    ctx.rig.soles[leg].map(|(j, offset)| pose.world[j] + pose.world_rot[j] * offset)
}
