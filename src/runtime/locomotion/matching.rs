//! Motion matching in the loop: when a character searches, its query and filter, and
//! what a result costs.

use glam::Vec3;

use super::data::LocomotionData;
use super::motion::{desired_speed, facing_yaw, path_point};
use super::state::{Body, Playback, SearchSlot};
use super::{Goal, Settings};
use crate::anim::rotation::{wrap_angle, yaw_quat};
use crate::db::format::frame_flags;
use crate::search::Filter;

/// How far a character's filter is relaxed after searches that found nothing: each empty
/// result drops the next condition, least important first; a match resets it.
pub(super) mod relax {
    /// Every condition.
    pub const NONE: u8 = 0;
    /// A foot early in its swing may be taken to the last third of a swing.
    pub const SWING_HALF: u8 = 1;
    /// No pace conditions (speed range, stop distance).
    pub const PACE: u8 = 2;
    /// Planted and swinging feet may change.
    pub const FEET: u8 = 3;
    /// No filter but the playing frames' exclusion.
    pub const ALL: u8 = 4;
}

/// Whether a character searches this frame.
pub(super) fn decide(
    lib: &LocomotionData,
    settings: &Settings,
    dt: f32,
    pb: &Playback,
    body: &Body,
    ss: &mut SearchSlot,
    forbid_tags: u64,
) {
    ss.timer += dt;
    ss.dwell += dt;
    let flags = lib.db.frame_flags()[pb.frame as usize];
    let planted = (flags >> frame_flags::PLANTED_SHIFT) & 0xff != 0;
    // A clip running into frames its tags forbid (onto an obstacle, into a jump) must be
    // left like a clip that ends.
    let end_zone = flags & frame_flags::END_ZONE != 0
        || pb.ended
        || lib.db.frame_tags()[pb.frame as usize] & forbid_tags != 0;
    // A clip that must be left is left once a foot is planted (a new clip starting in the
    // middle of a flight would put the feet down at once), or when it has ended.
    let must = body.fresh
        || (end_zone && !body.arrived && (planted || pb.ended))
        || ss.waited >= settings.max_wait;
    // Steady walking stays in its clip: no new pick within `min_dwell` of the last
    // transition unless something forces it.
    let may = planted
        && !body.arrived
        && (ss.repath || (ss.timer >= settings.search_interval && ss.dwell >= settings.min_dwell));
    ss.wants = must || may || (ss.repath && ss.waited > 0);
    ss.forced = must || ss.repath;
}

/// Fills the query and filter of a character from its path and current frame.
#[allow(clippy::too_many_arguments)]
pub(super) fn build_query(
    lib: &LocomotionData,
    settings: &Settings,
    goal: &Goal,
    pb: &Playback,
    body: &Body,
    ss: &SearchSlot,
    q: &mut [f32],
    filter: &mut Filter,
) {
    let f = pb.frame as usize;
    let remaining = goal.path.remaining(body.s);
    let moving = goal.speed > 0.0 && goal.path.length() >= 1e-3;
    let near_stop = moving && lib.has_stops && in_stop_zone(lib, settings, goal, pb, remaining);

    lib.db.frame_features(f, q);
    let inv = yaw_quat(-body.yaw.value);
    let here = body.position;
    for (i, &dist) in lib.distances.iter().enumerate() {
        let s = body.s + dist;
        let p = path_point(&goal.path, s);
        let local = inv * Vec3::new(p.x - here.x, 0.0, p.z - here.z);
        let (dx, dz) = (
            lib.trajectory.start + 2 * i,
            lib.trajectory.start + 2 * i + 1,
        );
        q[dx] = lib.normalise(dx, local.x);
        q[dz] = lib.normalise(dz, local.z);
        let yaw = facing_yaw(goal, s, p, body.yaw.value);
        let rel = wrap_angle(yaw - body.yaw.value);
        let (fs, fc) = (lib.facing.start + 2 * i, lib.facing.start + 2 * i + 1);
        q[fs] = lib.normalise(fs, rel.sin());
        q[fc] = lib.normalise(fc, rel.cos());
    }
    for (i, &t) in lib.times.iter().enumerate() {
        let p = path_point(&goal.path, body.s + goal.speed * t);
        let local = inv * Vec3::new(p.x - here.x, 0.0, p.z - here.z);
        let (dx, dz) = (lib.time.start + 2 * i, lib.time.start + 2 * i + 1);
        q[dx] = lib.normalise(dx, local.x);
        q[dz] = lib.normalise(dz, local.z);
    }
    if q.iter().any(|v| !v.is_finite()) {
        // Bad input upstream (it cannot come from a valid path): search on the pose alone.
        for (d, v) in q.iter_mut().enumerate() {
            if !v.is_finite() {
                *v = lib.db.feature(f, d);
            }
        }
    }

    *filter = if ss.relax >= relax::ALL {
        Filter::default()
    } else {
        Filter::transitions()
    };
    // Never jump to the frames around the one playing (continuing is scored on its own):
    // that would stutter.
    let span = lib.clip_span(pb.clip as usize);
    let window = (settings.exclude_window * span.fps).ceil() as u32;
    let (first, last) = (span.first as u32, (span.first + span.frames) as u32);
    filter.exclude[0] = pb.frame.saturating_sub(window).max(first)..(pb.frame + window).min(last);
    let planted = (lib.db.frame_flags()[f] >> frame_flags::PLANTED_SHIFT) & 0xff;
    if ss.relax < relax::FEET && planted != 0 && !body.fresh {
        // The same feet planted and the same feet swinging: the planted ones stay locked
        // and the swinging ones keep swinging toward a landing the new clip predicts.
        let all = (1u32 << lib.legs) - 1;
        filter.require_flags |= planted << frame_flags::PLANTED_SHIFT;
        filter.forbid_flags |= (all & !planted) << frame_flags::PLANTED_SHIFT;
        // A swinging foot before the last third of its swing is not taken into the last
        // third of one: it is never made to land at once, far from its landing. (One
        // landing may go back to an earlier point of a swing: it swings a little longer.)
        if ss.relax < relax::SWING_HALF {
            let swinging = all & !planted;
            let late = (lib.db.frame_flags()[f] >> frame_flags::LATE_SWING_SHIFT) & swinging;
            filter.forbid_flags |= (swinging & !late) << frame_flags::LATE_SWING_SHIFT;
        }
    }
    if ss.relax < relax::PACE {
        if !moving {
            filter.speed = 0.0..lib.stop_speed.max(0.05) * 2.0;
        } else if near_stop {
            filter.stop_distance = stop_range(settings, remaining);
        } else {
            let reach = if goal.stop_at_end {
                remaining.min(settings.stop_radius)
            } else {
                settings.stop_radius
            };
            filter.stop_distance = reach..f32::INFINITY;
            let v = desired_speed(lib, settings, goal, remaining);
            filter.speed = v * 0.75..v * 1.35 + 0.1;
        }
    }
}

/// Whether a character stopping at its path's end is near enough to search for a clip that
/// stops there: the goal nearer than twice the distance the playing pace needs to brake at
/// `stop_deceleration` (v²/a), and within `stop_radius`. (Searched for from further away,
/// a database with few stops puts the character on whichever stopping clip fits the
/// distance, turning or not, long before it has to stop.)
pub(super) fn in_stop_zone(
    lib: &LocomotionData,
    settings: &Settings,
    goal: &Goal,
    pb: &Playback,
    remaining: f32,
) -> bool {
    if !goal.stop_at_end {
        return false;
    }
    let f = pb.frame as usize;
    // On a clip stopping on the goal the character stays in the zone, however slow its
    // last steps are.
    let stop = lib.db.stop_distance()[f];
    let range = stop_range(settings, remaining);
    let stopping_here =
        remaining <= settings.stop_radius && stop >= range.start && stop <= range.end;
    let pace = lib.db.speed()[f];
    let zone = (pace * pace / settings.stop_deceleration.max(0.01)).min(settings.stop_radius);
    stopping_here || remaining <= zone.max(END_REACHED)
}

/// Within this distance of its path's end a character stopping there has reached it,
/// metres (the stop range's slack as well).
const END_REACHED: f32 = 0.05;

/// The stop distances of clips that stop on a goal `remaining` metres ahead within the
/// stop scale limits.
fn stop_range(settings: &Settings, remaining: f32) -> std::ops::Range<f32> {
    remaining / settings.max_stop_scale..remaining / settings.min_stop_scale + END_REACHED
}

/// What continuing the playing frame is worth to a search: its cost with this query when
/// continuing is allowed (else +∞), and whether that cost may bound the search.
///
/// Continuing is allowed whatever the filter says of the frame playing now (a speed range
/// must not cut a clip off mid-stride), unless its pace is far from the desired one, its
/// clip is ending, or the character has just been placed. Only a frame that beats it is
/// worth a transition, so it bounds the search (`max_cost`), and a bounded search that finds
/// nothing means "keep playing". Where an empty filter must be told apart from that, so the
/// filter is relaxed step by step, the search stays unbounded: near a stop (the clip must
/// stop on the goal), standing, and once the filter has been relaxed. Frames with a tag in
/// `forbid_tags` are never continued.
#[allow(clippy::too_many_arguments)]
pub(super) fn continuing(
    lib: &LocomotionData,
    settings: &Settings,
    goal: &Goal,
    pb: &Playback,
    body: &Body,
    ss: &SearchSlot,
    query: &[f32],
    forbid_tags: u64,
) -> (f32, bool) {
    let f = pb.frame as usize;
    let speed = lib.db.speed()[f];
    let remaining = goal.path.remaining(body.s);
    let v = desired_speed(lib, settings, goal, remaining);
    // Asked to stand (speed 0), only a standing clip may go on.
    let pace_ok = if v <= 0.0 {
        speed <= lib.stop_speed.max(0.05) * 2.0
    } else {
        speed >= 0.5 * v && speed <= 2.0 * v + 0.3
    };
    let ending = pb.ended
        || lib.db.frame_flags()[f] & frame_flags::END_ZONE != 0
        || lib.db.frame_tags()[f] & forbid_tags != 0;
    // At the goal (marking time at the path's end), a clip that does not stop there is
    // left for one that does, unless the stop range has been relaxed for finding nothing.
    let marking_time = goal.stop_at_end
        && lib.has_stops
        && v > 0.0
        && remaining < END_REACHED
        && ss.relax < relax::PACE
        && lib.db.stop_distance()[f] > stop_range(settings, remaining).end;
    if !pace_ok || ending || marking_time {
        return (f32::INFINITY, false);
    }
    let cost = current_cost(lib, query, lib.multipliers(settings.samples), pb.frame);
    let stopping = in_stop_zone(lib, settings, goal, pb, remaining);
    let standing = v <= 0.0 || goal.path.length() < 1e-3;
    let bounded = settings.bound_searches && !(body.fresh || stopping || standing || ss.relax > 0);
    (cost, bounded)
}

/// The cost of continuing with `frame` (no transition cost).
pub(super) fn current_cost(
    lib: &LocomotionData,
    query: &[f32],
    multipliers: &[f32],
    frame: u32,
) -> f32 {
    let features = lib.db.features();
    let mut cost = 0.0;
    for (d, (q, m)) in query.iter().zip(multipliers).enumerate() {
        let v = q - features.get(frame as usize, d);
        cost += m * v * v;
    }
    if cost.is_finite() {
        cost
    } else {
        f32::INFINITY
    }
}

/// Mean distance (metres) between the desired trajectory positions of a query and those
/// of the chosen frame, at the distance samples.
pub(super) fn trajectory_error(lib: &LocomotionData, query: &[f32], frame: u32) -> f32 {
    let mut sum = 0.0;
    let k = lib.distances.len();
    for i in 0..k {
        let (dx, dz) = (
            lib.trajectory.start + 2 * i,
            lib.trajectory.start + 2 * i + 1,
        );
        let (qx, qz) = (
            lib.denormalise(dx, query[dx]),
            lib.denormalise(dz, query[dz]),
        );
        let (cx, cz) = (lib.raw(dx, frame as usize), lib.raw(dz, frame as usize));
        sum += ((qx - cx).powi(2) + (qz - cz).powi(2)).sqrt();
    }
    if k > 0 { sum / k as f32 } else { 0.0 }
}

#[cfg(all(test, feature = "offline"))]
mod tests {
    use super::*;
    use crate::db::Database;
    use crate::offline::bake::{BakeConfig, bake_to_bytes};
    use crate::runtime::locomotion::Facing;
    use crate::runtime::route::Route;
    use crate::runtime::spring::Spring;

    fn synth_db(names: &[&str]) -> Vec<u8> {
        let inputs: Vec<std::path::PathBuf> = names
            .iter()
            .map(|n| {
                std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                    .join(format!("data/synth/{n}.bvh"))
            })
            .collect();
        bake_to_bytes(&inputs, &BakeConfig::default(), &|| {})
            .unwrap()
            .0
    }

    /// A query built from a clip's own root path equals the clip's stored trajectory
    /// features: the runtime and the bake agree on spaces, signs and normalisation.
    #[test]
    fn a_clips_own_path_gives_its_own_trajectory_features() {
        let bytes = synth_db(&["turn_right_90", "walk", "strafe_left", "start_stop"]);
        let db = std::sync::Arc::new(Database::from_bytes(&bytes).unwrap());
        let lib = LocomotionData::new(db.clone()).unwrap();
        for clip in 0..db.clip_count() {
            let span = lib.clip_span(clip);
            for local in [0usize, 20, 50] {
                let g = span.first + local;
                // The clip's root from this frame on, as a path.
                let points: Vec<Vec3> = (local..span.frames)
                    .map(|l| lib.root_at(&span, l as f32).position)
                    .collect();
                let root = lib.root_at(&span, local as f32);
                let goal = Goal {
                    path: Route::polyline(&points).unwrap(),
                    facing: Facing::Path,
                    speed: 1.0,
                    stop_at_end: false,
                };
                let body = Body {
                    position: root.position,
                    yaw: Spring {
                        value: root.yaw,
                        velocity: 0.0,
                    },
                    ..Body::default()
                };
                let pb = Playback {
                    clip: clip as u32,
                    time: local as f32,
                    frame: g as u32,
                    ended: false,
                };
                let mut q = vec![0.0; lib.dims()];
                let mut filter = Filter::default();
                build_query(
                    &lib,
                    &Settings::default(),
                    &goal,
                    &pb,
                    &body,
                    &SearchSlot::default(),
                    &mut q,
                    &mut filter,
                );
                for d in lib.trajectory.clone() {
                    let (want, got) = (lib.raw(d, g), lib.denormalise(d, q[d]));
                    assert!(
                        (want - got).abs() < 0.03,
                        "clip {clip} frame {local} dim {d}: stored {want}, query {got}"
                    );
                }
                assert!(trajectory_error(&lib, &q, g as u32) < 0.03);
            }
        }
    }
}
