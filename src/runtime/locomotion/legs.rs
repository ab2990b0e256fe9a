//! The leg phases: where each ankle must go for its footbase target with the whole foot on
//! or above the ground (the foot tilted to the ground under it), how far the pelvis must
//! come down so every target is in reach, the pose placed in the world, two-bone IK, and
//! the sole points of the posed feet.

use glam::{Quat, Vec3};

use super::feet::{FrameCtx, LegFrame, clip_footbase, frame_step, sample_at};
use super::state::{Body, CORRECTION_TIME, Foot, PoseBuffers, SoleLock};
use crate::anim::rotation::{wrap_angle, yaw_quat};
use crate::anim::stride::Footstep;
use crate::runtime::ik::{knee_bend, solve_two_bone_bent};
use crate::runtime::spring::Spring;

/// The most a foot is tilted to the ground under it, radians.
const MAX_TILT: f32 = 0.5;

/// Ground whose normal is further than this from the vertical (its cosine; 50°) is too
/// steep to stand on: a foot over it does not tilt to it.
const STEEP_GROUND_COS: f32 = 0.64;

/// The part of a leg's length over which IK eases into full extension (soft IK).
const SOFT_REACH: f32 = 0.06;

/// The frames ahead at which a swinging foot's sole points are checked against the
/// ground they are about to meet.
const CLEARANCE_LOOKAHEAD: [u32; 4] = [2, 4, 6, 8];

/// The most a swinging foot is lifted ahead of ground it is about to meet, in leg lengths.
const MAX_CLEARANCE: f32 = 0.3;

/// How fast that lift follows what the sole points ahead need, seconds.
const CLEARANCE_HALFLIFE: f32 = 0.05;

/// Below this offset of the animated knee from its hip-ankle line (in thigh lengths) the
/// knee plane leans on the side the knee last clearly bent to.
const KNEE_PLANE_BEND: f32 = 0.1;

/// How long after lift-off and before the strike a swinging foot is eased off and onto
/// the ground, seconds.
const GROUND_EASE: f32 = 0.1;

/// How much further out than the clip's own ankle a goal may bring the pelvis down, in
/// leg lengths.
const SLACK: f32 = 0.15;

/// A planted foot moves its lock to the other sole point once that is this much lower,
/// metres.
const LOCK_SWITCH: f32 = 0.001;

/// The furthest a sole lock holds a foot from where the animation puts it, in leg
/// lengths (hip to ankle); beyond it the lock is dragged along.
const MAX_LOCK_SHIFT: f32 = 0.2;

/// Where one ankle goes and how the foot below it turns.
#[derive(Clone, Copy, Default)]
pub(super) struct AnkleGoal {
    /// The ankle target (world).
    pub(super) position: Vec3,
    /// The rotation of the foot (the ankle and every joint below it) relative to the
    /// animated pose, world space.
    pub(super) turn: Quat,
    /// How far a planted foot's sole lock moved it (world, horizontal).
    pub(super) shift: Vec3,
}

/// The world position of joint `j` of the animated pose (no pelvis drop).
#[inline]
fn animated(ctx: &FrameCtx, body: &Body, pose: &PoseBuffers, j: usize) -> Vec3 {
    ctx.to_world(body, 0.0, pose.cs[j])
}

/// At a transition, the new clip's ankle relative to its footbase one frame before the
/// playing time (character space), when the pose phase decoded that frame.
fn new_clip_ankle_offset_before(ctx: &FrameCtx, pose: &PoseBuffers, leg: usize) -> Option<Vec3> {
    let t = pose.before_time?;
    let fb = clip_footbase(ctx.lib, &sample_at(ctx.lib, &ctx.span, leg, t));
    let root = ctx.lib.root_at(&ctx.span, t);
    let fb_cs = yaw_quat(-root.yaw) * (fb.position - root.position);
    Some(pose.before_cs[ctx.rig.chains[leg][2]] - fb_cs)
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
    // The foot's turn from the animated footbase to the target and the ankle relative to
    // the footbase, both continuous through a transition (the foot keeps its pose on the
    // footstep and eases into the new clip's).
    let raw_turn = wrap_angle(target.yaw - frame.anim.yaw);
    let raw = ctx.facing.inverse() * frame.ankle_offset;
    let last_offset = foot.last_ankle_offset;
    if ctx.transitioned {
        // Both go on by their last step in this frame too, as the pose does (held, the
        // offset stopped for a frame while the pose below the ankle went on, and a paw's
        // sole point jumped).
        let turned = foot.last_yaw_turn + foot.yaw_turn_step;
        foot.yaw_blend.value = wrap_angle(foot.yaw_blend.value + turned - raw_turn);
        foot.ankle_blend.value += foot.last_ankle_offset + foot.ankle_step - raw;
        // The ankle goes on relative to its footbase at the speed it had: the new clip's
        // ankle offset one frame earlier gives its own speed.
        foot.ankle_blend.velocity = match new_clip_ankle_offset_before(ctx, pose, leg) {
            Some(before) if ctx.dt > 0.0 => {
                let v = (foot.ankle_step - (raw - before)) / ctx.dt;
                if v.is_finite() { v } else { Vec3::ZERO }
            }
            _ => Vec3::ZERO,
        };
    } else {
        foot.yaw_blend.decay(&ctx.decay);
        foot.ankle_blend.decay(&ctx.decay);
    }
    let last_turn = foot.last_yaw_turn;
    foot.last_yaw_turn = raw_turn + foot.yaw_blend.value;
    let step = wrap_angle(foot.last_yaw_turn - last_turn);
    foot.yaw_turn_step = if step.is_finite() { step } else { 0.0 };
    foot.last_ankle_offset = raw + foot.ankle_blend.value;
    foot.ankle_step = frame_step(last_offset, foot.last_ankle_offset);
    let yaw_turn = yaw_quat(foot.last_yaw_turn);
    // The ground's slope under the foot, damped, limited.
    let n = ctx
        .ground
        .ground_under(target.position.x, target.position.z, target.position.y)
        .map_or(Vec3::Y, |h| h.normal);
    // A face too steep to stand on is a step's riser (or a wall), not ground a foot tilts
    // to: the foot keeps the tilt it has.
    let n = if n.y >= STEEP_GROUND_COS {
        n
    } else if foot.tilt.value.is_finite() && foot.tilt.value != Vec3::ZERO {
        foot.tilt.value
    } else {
        Vec3::Y
    };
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
    let mut position = target.position + turn * (ctx.facing * foot.last_ankle_offset);
    // Where the foot's points land with the ankle at `at`.
    let point = |at: Vec3, j: usize, local: Vec3| -> Vec3 {
        let rel = animated(ctx, body, pose, j) - a_anim + ctx.facing * (pose.global_rot[j] * local);
        at + turn * rel
    };
    let clearance = |p: Vec3| ctx.ground_under(p).map_or(f32::INFINITY, |g| p.y - g);
    let soles = ctx.rig.soles[leg];
    // A planted foot stands on the ground; a swinging one is kept above it, and eased off
    // the ground over the first GROUND_EASE seconds after lift-off and onto it over the last
    // before the strike, so it neither jumps off the ground nor drops onto it.
    if foot.out.planted {
        foot.air_time = 0.0;
        foot.landing_ease = 1.0;
    } else {
        foot.air_time += ctx.dt;
    }
    let ease = if foot.out.planted {
        1.0
    } else if let Some(c) = foot.correction {
        // A corrective step comes down onto the ground as it lands.
        let x = (c.elapsed / CORRECTION_TIME).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    } else {
        let rec = ctx.lib.stride(frame.samples.stride);
        let [_, _, strike, _] = rec.events.map(|e| e.get());
        let now = ctx.span.first as f32 + ctx.pb.time;
        let window = GROUND_EASE * ctx.span.fps;
        let ramp = |x: f32| {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        // Off the ground by the foot's own time in the air (a transition does not make it
        // lift off again); onto it by the clip's time to the strike, never faster than a
        // landing (a transition may bring the strike closer at once).
        let lifting = ramp(1.0 - foot.air_time / GROUND_EASE);
        let landing = ramp(1.0 - (strike - now) / window);
        let landing = if landing.is_finite() { landing } else { 0.0 };
        let most = (1.5 * ctx.dt / GROUND_EASE).max(0.0);
        foot.landing_ease += (landing - foot.landing_ease).clamp(-most, most);
        lifting.max(foot.landing_ease)
    };
    // Lifts the foot out of the ground and eases it onto it by `ease`.
    let ground_it = |position: &mut Vec3, ease: f32| -> [f32; 2] {
        let c = soles.map(|(j, o)| clearance(point(*position, j, o)));
        let sole = c[0].min(c[1]);
        let lift = if sole < 0.0 { -sole } else { -sole * ease };
        if lift.is_finite() {
            position.y += lift;
            c.map(|x| x + lift)
        } else {
            c
        }
    };
    if foot.out.planted || foot.correction.is_some() {
        foot.clearance = Spring::default();
    } else {
        // A swinging foot about to meet higher ground (a step's edge, a bump) lifts ahead
        // of it, eased, instead of being pushed up in the frame a sole point crosses it:
        // the sole points moved on by their last horizontal step a few frames ahead.
        // Never past the footstep it lands on: the foot stops there (a riser beyond its
        // landing is not in its way).
        let mut need = 0.0f32;
        let step = Vec3::new(foot.step.x, 0.0, foot.step.z);
        let left = Vec3::new(
            foot.next.position.x - target.position.x,
            0.0,
            foot.next.position.z - target.position.z,
        )
        .length();
        let now = soles.map(|(j, o)| point(position, j, o));
        for k in CLEARANCE_LOOKAHEAD {
            let ahead = step * k as f32;
            let length = ahead.length();
            let ahead = if length > left {
                ahead * (left / length)
            } else {
                ahead
            };
            for p in now {
                need = need.max(-clearance(p + ahead));
            }
        }
        if !need.is_finite() {
            need = 0.0;
        }
        foot.clearance.update(
            need.min(MAX_CLEARANCE * ctx.rig.leg_lengths[leg]),
            CLEARANCE_HALFLIFE,
            ctx.dt,
        );
        position.y += foot.clearance.value;
    }
    let c = ground_it(&mut position, ease);
    // A planted foot stands still on the sole point it rests on: the lowest one, kept until
    // the other is clearly lower (the foot rolls from heel to toe about the point that is
    // down). Lifted, the correction decays.
    if foot.out.planted {
        let lowest = usize::from(c[1] < c[0]);
        let shift = foot.lock_shift.value;
        let lock = match foot.lock {
            Some(l) if c[l.point] <= c[1 - l.point] + LOCK_SWITCH => l,
            _ => {
                let (j, o) = soles[lowest];
                SoleLock {
                    point: lowest,
                    at: point(position, j, o) + shift,
                }
            }
        };
        let (j, o) = soles[lock.point];
        let here = point(position, j, o);
        let mut shift = Vec3::new(lock.at.x - here.x, 0.0, lock.at.z - here.z);
        // Never further than the leg allows: a lock out of reach is dragged along.
        let max = MAX_LOCK_SHIFT * ctx.rig.leg_lengths[leg];
        if shift.length() > max {
            shift = shift.normalize() * max;
        }
        let at = here + shift;
        foot.lock = Some(SoleLock {
            point: lock.point,
            at: Vec3::new(at.x, lock.at.y, at.z),
        });
        foot.lock_shift.value = shift;
        foot.lock_shift.velocity = Vec3::ZERO;
    } else {
        foot.lock = None;
        foot.lock_shift.decay(&ctx.decay);
    }
    let shift = foot.lock_shift.value;
    if shift != Vec3::ZERO && shift.is_finite() {
        position += shift;
        // On sloped ground the shifted foot is put back on it (a swinging one only out of
        // it: eased onto it twice, a swing's landing had jumped with the ease).
        ground_it(&mut position, if foot.out.planted { ease } else { 0.0 });
    }
    AnkleGoal {
        position,
        turn,
        shift,
    }
}

/// How far the pelvis must come down for every ankle goal to be in reach vertically (never
/// more than 0.6 leg lengths).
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
        let reach = length * (crate::runtime::ik::REACH - SOFT_REACH);
        // Only a little further out than the clip's own ankle: a goal lower than the clip's
        // foot (a step down) brings the pelvis down; a goal far further out does not
        // (crouching would barely reach it: the foot falls short and steps).
        let out = Vec3::new(a.x - h.x, 0.0, a.z - h.z).length();
        let d = Vec3::new(g.position.x - h.x, 0.0, g.position.z - h.z)
            .length()
            .min(out + SLACK * length);
        if d < reach {
            let top = g.position.y + (reach * reach - d * d).sqrt();
            need = need.max(h.y - top);
        }
    }
    if need.is_finite() {
        need.max(0.0).min(0.6 * longest)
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
    foot: &mut Foot,
) -> Footstep {
    let target = foot.out.target;
    let [hip, knee, ankle] = ctx.rig.chains[leg];
    let (h, k, a) = (pose.world[hip], pose.world[knee], pose.world[ankle]);
    let forward = ctx.facing * Vec3::Z;
    // The knee plane: the animated knee's side while the leg is clearly bent; as the clip's
    // leg straightens (its knee's side is then noise, and flips from frame to frame) the
    // side it last clearly bent to takes over, wholly once the knee is straight or bent
    // slightly backwards (a capture's hyperextended knee at the strike). Only a clear bend
    // moves that side, so the noise never feeds back into it.
    let threshold = KNEE_PLANE_BEND * (k - h).length();
    let axis = (goal.position - h).normalize_or(-Vec3::Y);
    let animated = knee_bend(h, k, a);
    let last = ctx.facing * foot.knee_side;
    let (bend, clear, turn) = knee_plane(animated, last, threshold, axis, foot.knee_turn);
    foot.knee_turn = turn;
    let dir = animated.normalize_or_zero();
    if clear >= 1.0 && dir.is_finite() {
        foot.knee_side = ctx.facing.inverse() * dir;
    }
    let sol = solve_two_bone_bent(h, k, a, goal.position, bend, forward, SOFT_REACH);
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
        position: target.position + goal.shift + (sol.ankle - goal.position),
        yaw: target.yaw,
    }
}

/// The side the knee bends to (the knee plane's normal within it, a unit vector) and how
/// clearly the animated knee says so (`clear`, 0 to 1, 1 once it bends by `threshold`):
/// the animated knee's side (`animated`, its offset from the hip-ankle line) while clearly
/// bent, turning toward the side it last clearly bent to (`last`) as it straightens. A
/// bend against `last` counts only as it grows large, from one to two thresholds: a knee
/// that really bends the other way, after a straight stretch, takes over again. Both
/// weights change continuously, and the way round is kept near the opposite side
/// (`previous`, the angle returned last frame), so the side never flips in a frame.
/// Returns the side, `clear` and the angle for the next frame.
fn knee_plane(
    animated: Vec3,
    last: Vec3,
    threshold: f32,
    axis: Vec3,
    previous: f32,
) -> (Vec3, f32, f32) {
    let len = animated.length();
    let dir = if len > 0.0 {
        animated / len
    } else {
        Vec3::ZERO
    };
    let opposed = if last == Vec3::ZERO {
        0.0
    } else {
        (-dir.dot(last)).clamp(0.0, 1.0)
    };
    let large = ((len - threshold) / threshold).clamp(0.0, 1.0);
    let clear = (len / threshold).min(1.0) * (1.0 - opposed * (1.0 - large));
    let clear = if clear.is_finite() { clear } else { 0.0 };
    let (side, angle) = turn_side(last, dir, clear, axis, previous);
    (side, clear, angle)
}

/// The knee's side `from` turned toward `to` by the fraction `x` of the angle between them
/// about `axis` (the hip-target line), so the side sweeps round the leg instead of passing
/// through nothing when the two are opposite. A zero `from` gives `to`, a zero `to` `from`.
/// Near the opposite side the way round is kept from `previous` (the angle turned last
/// frame), so the side does not swap from one way to the other as `to` passes behind
/// `from`. Returns the side and the angle between `from` and `to` taken that way.
fn turn_side(from: Vec3, to: Vec3, x: f32, axis: Vec3, previous: f32) -> (Vec3, f32) {
    use std::f32::consts::{PI, TAU};
    let flat = |v: Vec3| (v - axis * v.dot(axis)).normalize_or_zero();
    let (f, t) = (flat(from), flat(to));
    if f == Vec3::ZERO {
        return (to, 0.0);
    }
    if t == Vec3::ZERO {
        return (from, 0.0);
    }
    let mut angle = axis.dot(f.cross(t)).atan2(f.dot(t));
    if previous.abs() > 0.5 * PI && previous.is_finite() {
        // Past the opposite side, on the way it was going (at most three quarters round).
        if angle - previous > PI {
            angle -= TAU;
        } else if previous - angle > PI {
            angle += TAU;
        }
        if angle.abs() > 1.5 * PI {
            angle -= TAU * angle.signum();
        }
    }
    let turned = Quat::from_axis_angle(axis, angle * x.clamp(0.0, 1.0)) * f;
    if turned.is_finite() {
        (turned, angle)
    } else {
        (from, 0.0)
    }
}

/// The heel and toe sole points of leg `leg` in the posed skeleton (world).
pub(super) fn sole_points(ctx: &FrameCtx, pose: &PoseBuffers, leg: usize) -> [Vec3; 2] {
    ctx.rig.soles[leg].map(|(j, offset)| pose.world[j] + pose.world_rot[j] * offset)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// As the animated knee's side sweeps from the remembered side round past the opposite
    /// one and on, either way, at any bend, the knee plane turns by little per step: it
    /// never flips. (The remembered side used to drop out at once when the animated one
    /// crossed the perpendicular: the knee jumped 11 cm sideways in a frame.)
    #[test]
    fn the_knee_plane_turns_continuously() {
        let axis = -Vec3::Y;
        let last = Vec3::Z;
        let threshold = 0.04;
        let lens = [0.2, 0.5, 0.9, 1.2, 1.5, 1.9, 2.5, 4.0].map(|x| x * threshold);
        for (len, way) in lens.into_iter().flat_map(|l| [(l, 1.0), (l, -1.0)]) {
            let (mut before, mut turn): (Option<Vec3>, f32) = (None, 0.0);
            for step in 0..=480 {
                let a = way * std::f32::consts::PI * step as f32 / 360.0;
                let animated = Quat::from_axis_angle(axis, a) * Vec3::Z * len;
                let (bend, clear, angle) = knee_plane(animated, last, threshold, axis, turn);
                turn = angle;
                assert!((0.0..=1.0).contains(&clear) && bend.is_finite());
                assert!((bend.length() - 1.0).abs() < 1e-4 && bend.dot(axis).abs() < 1e-4);
                if let Some(b) = before {
                    let turn = b.angle_between(bend);
                    assert!(
                        turn < 0.05,
                        "len {len}, at {a} rad: the plane turns {turn} rad in a step"
                    );
                }
                before = Some(bend);
            }
        }
    }

    /// A small bend against the remembered side is noise: the plane stays; a large one
    /// takes over; a clear bend along any side is that side.
    #[test]
    fn the_knee_plane_keeps_its_side_against_noise() {
        let (axis, last, t) = (-Vec3::Y, Vec3::Z, 0.04);
        let (b, c, _) = knee_plane(-Vec3::Z * 0.5 * t, last, t, axis, 0.0);
        assert!(b.distance(last) < 1e-5 && c == 0.0);
        let (b, c, _) = knee_plane(-Vec3::Z * 3.0 * t, last, t, axis, 0.0);
        assert!(b.distance(-Vec3::Z) < 1e-4 && c == 1.0);
        let (b, c, _) = knee_plane(Vec3::X * 2.0 * t, last, t, axis, 0.0);
        assert!(b.distance(Vec3::X) < 1e-4 && c == 1.0);
        // With nothing remembered, the animated side, however small.
        let (b, _, _) = knee_plane(Vec3::X * 0.1 * t, Vec3::ZERO, t, axis, 0.0);
        assert!(b.normalize().distance(Vec3::X) < 1e-4);
    }

    /// A bend of one to two thresholds almost exactly against the remembered side, whose
    /// sideways part is noise (a hyperextended knee), does not swap the way round from one
    /// frame to the next: the plane stays on the side it turned to.
    #[test]
    fn the_knee_plane_keeps_its_way_round_behind_the_remembered_side() {
        let (axis, last, t) = (-Vec3::Y, Vec3::Z, 0.04);
        let mut turn = 0.0;
        let mut before: Option<Vec3> = None;
        for frame in 0..40 {
            // Sideways noise of ±1 mm on a 6 cm bend backwards.
            let noise = if frame % 2 == 0 { 0.001 } else { -0.001 };
            let animated = Vec3::new(noise, 0.0, -1.5 * t);
            let (bend, clear, angle) = knee_plane(animated, last, t, axis, turn);
            turn = angle;
            assert!(clear > 0.0 && clear < 1.0, "{clear}");
            if let Some(b) = before {
                assert!(b.angle_between(bend) < 0.1, "frame {frame}: {b} -> {bend}");
            }
            before = Some(bend);
        }
    }
}
