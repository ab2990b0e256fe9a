//! Locomotion: characters that follow paths with motion matching, footstep prediction,
//! stride retargeting and IK — the system of the talk working as a whole.
//!
//! A [`Crowd`] holds any number of characters of one database, as arrays of small
//! components (goal, playback, body, search state, feet, pose buffers). One call,
//! [`Crowd::update`], runs a frame for all of them:
//!
//! 1. **Playback and root motion on the path.** Each character plays database frames; the
//!    clip's root-motion *distance* (scaled for speed, slopes, corners and stopping) is how
//!    far it moves along its path, and the path says where. Facing follows the path or
//!    looks at a target (strafing, walking backwards), through a damped spring.
//! 2. **Motion matching.** On an interval, on a path change and at a clip's end, a query
//!    is built from the path (positions and facings at the schema's *distances*, in
//!    character space) and the current frame's pose features, with filters: transitions
//!    only into frames where the foot planted now is planted too, never into end zones,
//!    speeds near the desired one, and near the end of the path clips that stop within
//!    reach of it. Requests run as one budgeted batch (forced and longest-waiting first);
//!    a transition starts only while a foot is planted and is blended by inertialization.
//! 3. **Footstep prediction** per foot: the remaining root-motion distance until the
//!    stride's next stance, advanced along the path, gives the character's transform when
//!    the foot lands; the stride's stored end offset places the footstep; a downward ray
//!    cast gives its height and normal (damped).
//! 4. **Stride retargeting.** The footbase is rebuilt between the previous footstep (where
//!    the foot really is) and the predicted next one from the stored trajectory sample;
//!    step height scales with the stride-length ratio; a planted foot is locked exactly.
//! 5. **IK.** The ankle target follows the footbase; the pelvis drops when a target would
//!    be out of reach; two-bone IK keeps the knee plane. The same code serves any number
//!    of legs.
//!
//! [`Mode::Baseline`] runs the same motion matching and path following with the feet as
//! the clip has them, for comparison.
//!
//! Layout: `crowd` (the arrays and the frame), `state` (the per-character components),
//! `motion` (step 1), `matching` (step 2), `feet` (steps 3 to 5), `data` (what the frame
//! needs of the database, worked out once).

mod character;
mod crowd;
mod data;
pub mod debug;
mod feet;
mod legs;
mod matching;
mod motion;
mod pose;
mod state;

pub use crowd::{
    CharacterId, Crowd, FootOutput, FootstepEvent, FrameStats, STICK_HALFLIFE, STICK_HORIZON,
};
pub use data::LocomotionData;

use glam::Vec3;

use crate::runtime::route::Route;

/// Stride retargeting and footstep prediction on, or the plain baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Footstep prediction, stride retargeting and IK.
    #[default]
    Retargeted,
    /// The feet as the clip has them (same motion matching and path following).
    Baseline,
}

/// Which trajectory samples the query uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajectorySamples {
    /// Positions and facings at fixed distances along the path (the talk's choice).
    #[default]
    Distance,
    /// Positions at fixed times at the desired speed (the classic choice, for comparison).
    Time,
}

/// How a crowd runs its searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchStrategy {
    /// One budgeted batch per frame over the pruned index, on the pool.
    #[default]
    Batched,
    /// The naive baseline for benchmarks: every request searched by brute force, one after
    /// another on the calling thread, with no budget.
    NaiveBruteForce,
}

/// Where a character looks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Facing {
    /// Along the path.
    #[default]
    Path,
    /// Toward a point while moving along the path (strafing, walking backwards).
    Target(Vec3),
    /// Along the path turned by this angle, radians (+ to the left): π walks backwards
    /// along it, ±π/2 sidesteps along it.
    PathOffset(f32),
    /// This yaw, radians about +Y (0 faces +Z), whichever way the path goes (a stick's
    /// facing: strafing, walking backwards).
    Direction(f32),
}

/// What a player's stick asks of a character each frame ([`Crowd::steer`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stick {
    /// The desired velocity on the ground, m/s (its length is the speed; zero stands).
    pub velocity: Vec3,
    /// The desired facing, radians about +Y; `None` faces the way it moves.
    pub facing: Option<f32>,
}

/// What a character is asked to do.
///
/// ```
/// use footfall::prelude::*;
/// use glam::Vec3;
///
/// // Walk to (0, 10) looking at a point to the left (strafing), and stop there.
/// let goal = Goal {
///     path: Route::polyline(&[Vec3::ZERO, Vec3::new(0.0, 0.0, 10.0)])?,
///     facing: Facing::Target(Vec3::new(-5.0, 0.0, 5.0)),
///     speed: 1.2,
///     stop_at_end: true,
/// };
/// # let _ = goal;
/// # Ok::<(), footfall::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// The path to follow (from its start, or from the point nearest the character when
    /// the goal replaces another).
    pub path: Route,
    /// Facing mode.
    pub facing: Facing,
    /// Desired speed, m/s.
    pub speed: f32,
    /// Stop exactly at the path's end: with a stopping clip when the database has one,
    /// else braking to a slow walk and halting on a frame with every foot planted
    /// ([`Settings::stop_deceleration`]). Without it the character keeps its gait and marks
    /// time at the end.
    pub stop_at_end: bool,
}

/// Tuning of the frame loop. The defaults are what the tests and benchmarks use; a JSON
/// file with any subset of the fields overrides them (`footfall simulate --settings`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Retargeted or baseline.
    pub mode: Mode,
    /// Trajectory schema of the queries.
    pub samples: TrajectorySamples,
    /// How searches run.
    pub strategy: SearchStrategy,
    /// Seconds between searches (more often on a path change or at a clip's end).
    pub search_interval: f32,
    /// Cost added to every frame but the current one (a bias for continuing).
    pub transition_cost: f32,
    /// Seconds after a transition before the next unforced search (a clip ending, a new
    /// path or a long wait still search at once): steady walking stays in its clip.
    pub min_dwell: f32,
    /// Frames within this many seconds of the one playing are never jumped to.
    pub exclude_window: f32,
    /// Half-life of the inertialization of a transition, seconds.
    pub blend_halflife: f32,
    /// Half-life of the facing spring, seconds.
    pub yaw_halflife: f32,
    /// Half-life of the root height and predicted footstep height and normal, seconds.
    pub ground_halflife: f32,
    /// Half-life of the speed scale, seconds.
    pub scale_halflife: f32,
    /// Root-motion scale limits for speed control.
    pub min_speed_scale: f32,
    /// Upper limit of the speed scale.
    pub max_speed_scale: f32,
    /// Slow down by this fraction of the slope's sine.
    pub slope_slowdown: f32,
    /// Slow down by this fraction for a half turn within `corner_lookahead`.
    pub corner_slowdown: f32,
    /// Metres ahead in which turns slow the character.
    pub corner_lookahead: f32,
    /// The farthest from the path's end that stopping clips are searched for (they are
    /// from twice the distance the playing pace needs to brake at `stop_deceleration`,
    /// v²/a, within this) and the root motion is scaled to stop exactly at the end, metres.
    pub stop_radius: f32,
    /// How fast a character stopping at its goal brakes, m/s². Stopping clips are searched
    /// for from v²/a before the goal (v: the playing clip's pace; within `stop_radius`).
    /// On a database with no stopping clip its desired speed falls as √(2·a·remaining) to a
    /// slow walk (a clip too fast for it is left, the speed control slows the rest), and it
    /// halts on the first frame at the end with every foot planted or a foot landing.
    pub stop_deceleration: f32,
    /// Scale limits of a stop (the search asks for clips that stop within them).
    pub min_stop_scale: f32,
    /// Upper limit of the stop scale.
    pub max_stop_scale: f32,
    /// How much of a longer stride's length ratio goes into the step height (1: the same
    /// ratio).
    pub step_height_increase: f32,
    /// How much of a shorter stride's ratio goes into it (less than 1 keeps toe clearance
    /// when slowing down).
    pub step_height_decrease: f32,
    /// Once a foot is in the air, how fast its predicted landing may move, m/s.
    pub prediction_follow_speed: f32,
    /// The same for a foot that was in the air when the clip changed. 0 (the default): it
    /// keeps the landing it was aimed at and the new clip's swing is retargeted to it; the
    /// prediction then holds through transitions (26.6 mm mean error against 68.6 mm when
    /// the new clip's prediction takes over), at the price of a leg that sometimes cannot
    /// quite reach a planted foot the body has moved away from.
    pub prediction_follow_speed_after_transition: f32,
    /// How fast such a kept landing comes toward the body once the leg falls short of it
    /// in the air (its ankle 2 cm or more from its goal in the last third of the swing),
    /// m/s, by no more than the leg falls short: 1 (the default) lands the foot where the
    /// leg reaches (on LAFAN1 zigzag a foot had landed up to 26 cm short of its footstep and
    /// stepped again at once), at the price of landings further from their prediction at
    /// lift-off; 0 keeps them where they were.
    pub unreached_landing_follow_speed: f32,
    /// Frames a deferred request may wait before it is forced.
    pub max_wait: u32,
    /// Bound searches by the cost of continuing the playing clip (`Query::max_cost`) where
    /// that cannot change a decision: about half the work per search, the same choices.
    pub bound_searches: bool,
    /// Compute world joint positions (for viewers and `joints.csv`).
    pub joints: bool,
    /// Record every search (`Crowd::searches`): allocates and scans the database per
    /// search, for debugging only.
    pub debug: bool,
    /// Tags every chosen frame must have (a name the database lacks is an error when the
    /// crowd is made).
    pub require_tags: Vec<String>,
    /// Tags no chosen frame may have (names the database lacks are ignored). The default
    /// forbids the bake's frame tags (`offline::bake::FRAME_TAGS`): `off_floor` (standing on
    /// obstacles, climbing, jumping) and `low_body` (crawling, crouching low, sitting).
    pub forbid_tags: Vec<String>,
}

/// The most worker threads a crowd or searcher takes.
pub const MAX_THREADS: usize = 256;

/// The most characters a crowd reserves room for up front (`Crowd::new`'s `capacity`; it
/// can grow past it by spawning).
pub const MAX_CAPACITY: usize = 1 << 20;

impl Settings {
    /// Checks every field: finite, in its range, lower limits not above upper ones. The
    /// error names the field and the range.
    pub fn validate(&self) -> Result<(), crate::error::Error> {
        let bad = |field: &str, v: f32, range: &str| {
            Err(crate::error::Error::InvalidArgument(format!(
                "settings.{field} must be {range}, got {v}"
            )))
        };
        let seconds: [(&str, f32); 8] = [
            ("search_interval", self.search_interval),
            ("min_dwell", self.min_dwell),
            ("exclude_window", self.exclude_window),
            ("blend_halflife", self.blend_halflife),
            ("yaw_halflife", self.yaw_halflife),
            ("ground_halflife", self.ground_halflife),
            ("scale_halflife", self.scale_halflife),
            ("corner_lookahead", self.corner_lookahead),
        ];
        for (field, v) in seconds {
            if !(v.is_finite() && (0.0..=60.0).contains(&v)) {
                return bad(field, v, "from 0 to 60");
            }
        }
        let non_negative: [(&str, f32); 6] = [
            ("transition_cost", self.transition_cost),
            ("slope_slowdown", self.slope_slowdown),
            ("corner_slowdown", self.corner_slowdown),
            ("step_height_increase", self.step_height_increase),
            ("step_height_decrease", self.step_height_decrease),
            ("stop_radius", self.stop_radius),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
                return bad(field, v, "from 0 to 1000");
            }
        }
        for (field, v) in [
            ("prediction_follow_speed", self.prediction_follow_speed),
            (
                "prediction_follow_speed_after_transition",
                self.prediction_follow_speed_after_transition,
            ),
            (
                "unreached_landing_follow_speed",
                self.unreached_landing_follow_speed,
            ),
        ] {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return bad(field, v, "a speed from 0 to 100 m/s");
            }
        }
        let a = self.stop_deceleration;
        if !(a.is_finite() && a > 0.0 && a <= 1000.0) {
            return bad("stop_deceleration", a, "above 0 and at most 1000");
        }
        for (lo_name, lo, hi_name, hi) in [
            (
                "min_speed_scale",
                self.min_speed_scale,
                "max_speed_scale",
                self.max_speed_scale,
            ),
            (
                "min_stop_scale",
                self.min_stop_scale,
                "max_stop_scale",
                self.max_stop_scale,
            ),
        ] {
            for (field, v) in [(lo_name, lo), (hi_name, hi)] {
                if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                    return bad(field, v, "above 0 and at most 100");
                }
            }
            if lo > hi {
                return Err(crate::error::Error::InvalidArgument(format!(
                    "settings.{lo_name} ({lo}) must not be above settings.{hi_name} ({hi})"
                )));
            }
        }
        if self.max_wait > 1000 {
            return Err(crate::error::Error::InvalidArgument(format!(
                "settings.max_wait must be at most 1000 frames, got {}",
                self.max_wait
            )));
        }
        Ok(())
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mode: Mode::Retargeted,
            samples: TrajectorySamples::Distance,
            strategy: SearchStrategy::Batched,
            search_interval: 0.1,
            transition_cost: 0.1,
            min_dwell: 0.65,
            exclude_window: 0.25,
            blend_halflife: 0.08,
            yaw_halflife: 0.12,
            ground_halflife: 0.04,
            scale_halflife: 0.15,
            min_speed_scale: 0.5,
            max_speed_scale: 1.15,
            slope_slowdown: 0.5,
            corner_slowdown: 0.3,
            corner_lookahead: 1.0,
            stop_radius: 4.0,
            stop_deceleration: 1.0,
            min_stop_scale: 0.7,
            max_stop_scale: 1.3,
            step_height_increase: 1.0,
            step_height_decrease: 0.5,
            prediction_follow_speed: 0.5,
            prediction_follow_speed_after_transition: 0.0,
            unreached_landing_follow_speed: 1.0,
            max_wait: 4,
            bound_searches: true,
            joints: true,
            debug: false,
            require_tags: Vec::new(),
            forbid_tags: crate::db::schema::FRAME_TAGS
                .iter()
                .map(|t| t.to_string())
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A field out of its range is an error that names it; the defaults pass.
    #[test]
    fn settings_are_checked_field_by_field() {
        assert!(Settings::default().validate().is_ok());
        let bad: [(&str, Settings); 5] = [
            (
                "prediction_follow_speed",
                Settings {
                    prediction_follow_speed: -0.1,
                    ..Settings::default()
                },
            ),
            (
                "unreached_landing_follow_speed",
                Settings {
                    unreached_landing_follow_speed: f32::INFINITY,
                    ..Settings::default()
                },
            ),
            (
                "blend_halflife",
                Settings {
                    blend_halflife: f32::NAN,
                    ..Settings::default()
                },
            ),
            (
                "stop_radius",
                Settings {
                    stop_radius: -1.0,
                    ..Settings::default()
                },
            ),
            (
                "min_speed_scale",
                Settings {
                    min_speed_scale: 2.0,
                    max_speed_scale: 1.0,
                    ..Settings::default()
                },
            ),
        ];
        for (field, s) in bad {
            let e = s.validate().expect_err(field).to_string();
            assert!(e.contains(&format!("settings.{field} ")), "{field}: {e}");
        }
    }
}
