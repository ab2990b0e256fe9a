//! Playback and root motion along the path: speed control, stopping at the goal, facing.

use glam::Vec3;

use super::data::LocomotionData;
use super::state::{Body, Playback};
use super::{Facing, Goal, Settings};
use crate::anim::rotation::{heading_of, wrap_angle};
use crate::db::format::frame_flags;
use crate::runtime::ground::Ground;
use crate::runtime::spring::Spring;

/// The path point at distance `s`, continued straight past the end (as the database
/// extrapolates clips that end).
pub(super) fn path_point(path: &crate::runtime::route::Route, s: f32) -> Vec3 {
    let len = path.length();
    if s <= len || len <= 0.0 {
        return path.position(s);
    }
    path.position(len) + path.tangent(len) * (s - len)
}

/// The yaw a character at distance `s` (at `position`) wants.
pub(super) fn facing_yaw(goal: &Goal, s: f32, position: Vec3, current: f32) -> f32 {
    match goal.facing {
        Facing::Path => {
            if goal.path.length() < 1e-3 {
                current
            } else {
                goal.path.heading(s.min(goal.path.length()))
            }
        }
        Facing::PathOffset(offset) => {
            if goal.path.length() < 1e-3 || !offset.is_finite() {
                current
            } else {
                crate::anim::rotation::wrap_angle(
                    goal.path.heading(s.min(goal.path.length())) + offset,
                )
            }
        }
        Facing::Direction(yaw) => {
            if yaw.is_finite() {
                yaw
            } else {
                current
            }
        }
        Facing::Target(t) => {
            let d = Vec3::new(t.x - position.x, 0.0, t.z - position.z);
            if d.is_finite() && d.length_squared() > 0.0025 {
                heading_of(d)
            } else {
                current
            }
        }
    }
}

/// The speed a character wants `remaining` metres from its path's end: the goal's, or,
/// stopping at the end on a database with no stopping clip, no faster than braking at
/// `settings.stop_deceleration` allows (down to twice the database's stop speed, a slow
/// walk's last steps).
pub(super) fn desired_speed(
    lib: &LocomotionData,
    settings: &Settings,
    goal: &Goal,
    remaining: f32,
) -> f32 {
    if !goal.stop_at_end || lib.has_stops || goal.speed <= 0.0 {
        return goal.speed;
    }
    let braking = (2.0 * settings.stop_deceleration * remaining.max(0.0)).sqrt();
    goal.speed.min(braking.max(lib.stop_speed.max(0.05) * 2.0))
}

/// How long a character may mark time at its goal looking for a stopping clip before it
/// halts on its own (on a frame with every foot planted or a foot landing), seconds.
pub(super) const MARKING_TIME_LIMIT: f32 = 1.0;

#[inline]
pub(super) fn interp(col: &[f32], g0: usize, g1: usize, u: f32) -> f32 {
    let (a, b) = (col[g0], col[g1]);
    if a.is_finite() && b.is_finite() {
        a + (b - a) * u
    } else {
        a
    }
}

/// Playback and root motion along the path.
pub(super) fn advance(
    lib: &LocomotionData,
    settings: &Settings,
    dt: f32,
    ground: &dyn Ground,
    goal: &Goal,
    pb: &mut Playback,
    body: &mut Body,
) {
    let span = lib.clip_span(pb.clip as usize);
    let (g0, g1, u) = span.frames_at(pb.time);
    let stop_before = interp(lib.db.stop_distance(), g0, g1, u);
    let old = lib.root_at(&span, pb.time);
    // Arrived: hold the (stopped) pose until a new goal comes.
    let play = if body.arrived { 0.0 } else { dt };
    let mut t = pb.time + play * span.fps;
    let mut travelled;
    pb.ended = false;
    if t > span.last() {
        if span.looping && span.frames > 1 && t >= span.frames as f32 {
            // Through the seam (the first frame follows the last, a step on) and on.
            t -= span.frames as f32;
            let dist = lib.db.root_column(crate::db::format::RootColumn::Distance);
            let last = span.first + span.frames - 1;
            let step = (dist[last] - dist[last - 1]).max(0.0);
            travelled = (dist[last] + step - old.distance).max(0.0)
                + (lib.root_at(&span, t).distance - dist[span.first]).max(0.0);
        } else if span.looping {
            travelled = (lib.root_at(&span, t).distance - old.distance).max(0.0);
        } else {
            t = span.last();
            pb.ended = true;
            travelled = (lib.root_at(&span, t).distance - old.distance).max(0.0);
        }
    } else {
        travelled = (lib.root_at(&span, t).distance - old.distance).max(0.0);
    }
    if !travelled.is_finite() {
        travelled = 0.0;
    }
    pb.time = t;
    pb.frame = span.frames_at(t).0 as u32;

    // The root-motion scale: stop exactly at the end, or follow the desired speed, slopes
    // and corners.
    let remaining = goal.path.remaining(body.s);
    let (h0, h1, hu) = span.frames_at(t);
    let clip_speed = interp(lib.db.speed(), h0, h1, hu);
    // (After the first pick the speed control starts where it wants to be.)
    let first = std::mem::take(&mut body.first_pick);
    if !body.clip_speed.value.is_finite() || first {
        body.clip_speed = Spring {
            value: clip_speed,
            velocity: 0.0,
        };
    }
    body.clip_speed
        .update(clip_speed, settings.scale_halflife * 2.0, dt);
    let stop_scale = remaining / stop_before;
    let stopping = goal.stop_at_end
        && remaining <= settings.stop_radius
        && stop_before.is_finite()
        && stop_before > 1e-3
        && (settings.min_stop_scale..=settings.max_stop_scale).contains(&stop_scale);
    // Asked to stand (speed 0), the character does not move along its path whatever its
    // clip does (the feet's strides shrink to nothing).
    let want = desired_speed(lib, settings, goal, remaining);
    let mut k_goal = if want > 0.0 { 1.0 } else { 0.0 };
    let v = body.clip_speed.value;
    if v > 0.05 && want > 0.0 {
        k_goal = (want / v).clamp(settings.min_speed_scale, settings.max_speed_scale);
    }
    let hit = ground.ground_under(body.position.x, body.position.z, body.position.y);
    if let Some(h) = hit {
        let sin = (1.0 - h.normal.y * h.normal.y).max(0.0).sqrt();
        k_goal *= 1.0 - settings.slope_slowdown * sin;
    }
    if goal.path.length() > 1e-3 {
        let a = goal.path.heading(body.s);
        let b = goal
            .path
            .heading((body.s + settings.corner_lookahead).min(goal.path.length()));
        let turn = (wrap_angle(b - a).abs() / std::f32::consts::PI).min(1.0);
        k_goal *= 1.0 - settings.corner_slowdown * turn;
    }
    if first {
        body.scale = Spring {
            value: k_goal,
            velocity: 0.0,
        };
    }
    body.scale.update(k_goal, settings.scale_halflife, dt);
    // The scale changes only when a foot plants (or by much): a foot in the air then lands
    // where it was predicted to at lift-off. Braking for a goal with no stopping clip to
    // take it there, it follows at once (the last steps shorten as the body slows).
    let braking = want < goal.speed && goal.stop_at_end && !lib.has_stops;
    let planted_bits = |f: usize| (lib.db.frame_flags()[f] >> frame_flags::PLANTED_SHIFT) & 0xff;
    let all_planted = planted_bits(pb.frame as usize) == (1u32 << lib.legs) - 1;
    let new_plant = planted_bits(pb.frame as usize) & !planted_bits(g0) != 0;
    if new_plant
        || body.fresh
        || first
        || braking
        || !body.held_scale.is_finite()
        || (body.scale.value - body.held_scale).abs() > 0.25
    {
        body.held_scale = body.scale.value;
    }
    let k = if stopping {
        // Self-consistent: the ratio of path left to clip distance left stays constant, so
        // the stop lands exactly on the path's end.
        body.scale.value = stop_scale;
        body.held_scale = stop_scale;
        stop_scale
    } else {
        body.held_scale
    };
    body.scale_now = k;
    body.s = (body.s + k * travelled).min(goal.path.length());
    if !body.s.is_finite() {
        body.s = 0.0;
    }
    let remaining = goal.path.remaining(body.s);
    let stop_after = interp(lib.db.stop_distance(), h0, h1, hu);
    // Arrived: the clip has stopped at the end; or, when no stopping clip can take the
    // character there (the database has none, or none was found within
    // `MARKING_TIME_LIMIT` of reaching the end), the first frame at the end with every
    // foot planted or a foot landing (the feet still in the air then rest on a footstep:
    // `feet::read_leg`).
    let at_end = goal.stop_at_end && remaining < 0.005;
    body.at_goal = if at_end && !body.arrived {
        body.at_goal + dt
    } else {
        0.0
    };
    let no_stop = !lib.has_stops || body.at_goal > MARKING_TIME_LIMIT;
    if at_end
        && (stop_after < 0.005
            || clip_speed < lib.stop_speed.max(0.05)
            || (no_stop && !stopping && (all_planted || new_plant)))
    {
        body.arrived = true;
    }

    // Position on the path (plus the decaying re-path offset), height from the ground.
    body.offset.update(settings.blend_halflife * 2.0, dt);
    let p = goal.path.position(body.s) + body.offset.offset;
    let ground_h = ground
        .ground_under(p.x, p.z, body.position.y.max(p.y))
        .map(|h| h.height);
    match ground_h {
        Some(h) if !body.height.value.is_finite() => body.height.value = h,
        Some(h) => body.height.update(h, settings.ground_halflife * 2.0, dt),
        None if !body.height.value.is_finite() => body.height.value = 0.0,
        None => {}
    }
    body.position = Vec3::new(p.x, body.height.value, p.z);

    // Facing.
    let want = facing_yaw(goal, body.s, body.position, body.yaw.value);
    let goal_yaw = body.yaw.value + wrap_angle(want - body.yaw.value);
    body.yaw.update(goal_yaw, settings.yaw_halflife, dt);
    if !body.yaw.value.is_finite() {
        body.yaw = Spring::default();
    }
}
