//! The crowd: characters as arrays of components, and the frame that updates them all.

use std::sync::Arc;

use glam::{Quat, Vec3};
use rayon::prelude::*;

use super::character::update_character;
use super::data::LocomotionData;
use super::debug::{self, SearchOutcome, SearchRecord};
use super::matching::{build_query, continuing, decide, relax, trajectory_error};
use super::motion::{advance, facing_yaw};
use super::state::{Body, Foot, Playback, PoseBuffers, SearchSlot};
use super::{Goal, SearchStrategy, Settings, Stick, TrajectorySamples};
use crate::anim::rotation::yaw_quat;
use crate::anim::stride::Footstep;
use crate::error::{Error, Result};
use crate::runtime::ground::Ground;
use crate::runtime::spring::{Inertializer, Spring};
use crate::search::{
    Budget, Filter, Kernel, Query, Request, Requests, Scratch, SearchResult, Searcher, brute_force,
};

/// A stable handle of a character (kept while others are spawned and removed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CharacterId(pub u32);

/// One foot's output for the frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootOutput {
    /// The footbase after IK (world).
    pub footbase: Footstep,
    /// The IK target (the retargeted footbase; the clip's in baseline mode).
    pub target: Footstep,
    /// Whether the foot rests on a footstep.
    pub planted: bool,
    /// The predicted (or locked) next footstep.
    pub next: Footstep,
    /// The damped ground normal under the next footstep.
    pub next_normal: Vec3,
    /// The heel and toe sole points of the posed foot (world, after IK): the points the
    /// foot stands on.
    pub soles: [Vec3; 2],
}

/// A foot landed this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootstepEvent {
    /// Character.
    pub character: CharacterId,
    /// Leg index.
    pub foot: u8,
    /// Where it landed (world).
    pub landed: Vec3,
    /// Where it was predicted to land when it lifted off (`None` if it never lifted off
    /// in this stride, e.g. right after a spawn or teleport, or if a transition to a clip
    /// with this foot planted cut its swing short and put it down where it was).
    pub predicted: Option<Vec3>,
    /// Whether a transition to another clip happened between lift-off and landing (the
    /// prediction at lift-off was made from the clip before it).
    pub interrupted: bool,
    /// A corrective step: the foot was planted where the leg could no longer reach (the
    /// body moved on faster than the clip's stance lasted) and stepped under the body.
    pub corrective: bool,
}

/// What a frame did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameStats {
    /// Characters updated.
    pub characters: usize,
    /// Search requests made.
    pub requests: usize,
    /// Of which forced (a clip ending, a new path, a first frame, a long wait).
    pub forced: usize,
    /// Searched to the end.
    pub searched: usize,
    /// Cut short by the budget.
    pub approximate: usize,
    /// Deferred to the next frame.
    pub deferred: usize,
    /// Transitions started.
    pub transitions: usize,
    /// Searches that found no frame passing the filter.
    pub no_match: usize,
    /// The longest any request had waited (frames).
    pub longest_wait: u32,
    /// Requests that had waited `max_wait` frames and ran outside the budget.
    pub overdue: usize,
    /// 16-frame blocks scored.
    pub blocks: u64,
}

/// Characters of one database, stored as arrays of components, updated together.
///
/// ```
/// use std::time::Duration;
/// use footfall::prelude::*;
/// use glam::Vec3;
///
/// let db = Database::open("tests/golden/tiny_v2.ffdb")?; // the tests' small database
/// // Validated once; owns the database, its search index baked in (or shares it: pass an `Arc`).
/// let data = LocomotionData::new(db)?;
/// let mut crowd = Crowd::new(data, Settings::default(), 2, 100)?;
/// let points = [Vec3::ZERO, Vec3::new(0.0, 0.0, 5.0), Vec3::new(3.0, 0.0, 8.0)];
/// let id = crowd.spawn(Goal {
///     path: Route::spline(&points, 0.1)?,
///     facing: Facing::Path,
///     speed: 1.3,
///     stop_at_end: true,
/// })?;
/// let ground = FlatGround { height: 0.0 };
/// let (mut rotations, mut translations) = (
///     vec![glam::Quat::IDENTITY; crowd.data().max_joints()],
///     vec![Vec3::ZERO; crowd.data().max_joints()],
/// );
/// for _frame in 0..600 {
///     // No allocation, no I/O, never a panic on bad input.
///     crowd.update(1.0 / 60.0, &ground, Budget::Time(Duration::from_micros(500)));
///     let joints = crowd.local_pose(id, &mut rotations, &mut translations)?;
///     let (position, yaw) = (crowd.position(id), crowd.yaw(id)); // None once removed
///     for event in crowd.events() { /* a foot landed: event.landed */ }
///     # let _ = (joints, position, yaw);
/// }
/// # assert!(crowd.position(id).unwrap().z > 2.0, "{:?}", crowd.position(id));
/// # Ok::<(), footfall::Error>(())
/// ```
pub struct Crowd {
    lib: Arc<LocomotionData>,
    settings: Settings,
    searcher: Arc<Searcher>,
    ids: Vec<CharacterId>,
    slot_of: Vec<u32>,
    goals: Vec<Goal>,
    playback: Vec<Playback>,
    bodies: Vec<Body>,
    search: Vec<SearchSlot>,
    feet: Vec<Foot>,
    poses: Vec<PoseBuffers>,
    queries: Vec<f32>,
    filters: Vec<Filter>,
    pending: Vec<u32>,
    results: Vec<SearchResult>,
    overdue: Vec<u32>,
    overdue_at: Vec<u32>,
    overdue_results: Vec<SearchResult>,
    kernel: Kernel,
    naive_scratch: Scratch,
    /// Tag masks every chosen frame must have, and must not have.
    tags: (u64, u64),
    events: Vec<FootstepEvent>,
    /// Frames run.
    ticks: u64,
    /// The last frame's searches (with `Settings::debug`).
    search_log: Vec<SearchRecord>,
}

impl std::fmt::Debug for Crowd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Crowd")
            .field("characters", &self.ids.len())
            .field("settings", &self.settings)
            .finish()
    }
}

/// Crowds smaller than this update on the calling thread (the pool's wake-up costs tens of
/// microseconds; a character's update about two).
const PARALLEL_FROM: usize = 48;

/// The pending requests of a frame, as the batch search sees them.
#[derive(Clone, Copy)]
struct PendingView<'a> {
    pending: &'a [u32],
    queries: &'a [f32],
    filters: &'a [Filter],
    playback: &'a [Playback],
    search: &'a [SearchSlot],
    multipliers: &'a [f32],
    dims: usize,
    transition_cost: f32,
}

impl Requests for PendingView<'_> {
    fn len(&self) -> usize {
        self.pending.len()
    }

    fn get(&self, i: usize) -> Request<'_> {
        let c = self.pending[i] as usize;
        Request {
            query: Query {
                features: &self.queries[c * self.dims..(c + 1) * self.dims],
                multipliers: self.multipliers,
                filter: &self.filters[c],
                current: Some(self.playback[c].frame),
                transition_cost: self.transition_cost,
                max_cost: if self.search[c].bounded {
                    self.search[c].continue_cost
                } else {
                    f32::INFINITY
                },
            },
            forced: self.search[c].forced,
            waited: self.search[c].waited,
        }
    }
}

impl Crowd {
    /// A crowd on `threads` worker threads (a dedicated pool), with room for `capacity`
    /// characters before its arrays grow. `data` is the crowd's own, or shared with other
    /// crowds through an `Arc`.
    pub fn new(
        data: impl Into<Arc<LocomotionData>>,
        settings: Settings,
        threads: usize,
        capacity: usize,
    ) -> Result<Crowd> {
        let lib = data.into();
        settings.validate()?;
        if capacity > super::MAX_CAPACITY {
            return Err(Error::InvalidArgument(format!(
                "capacity must be at most {}, got {capacity}",
                super::MAX_CAPACITY
            )));
        }
        if !(1..=super::MAX_THREADS).contains(&threads) {
            return Err(Error::InvalidArgument(format!(
                "threads must be from 1 to {}, got {threads}",
                super::MAX_THREADS
            )));
        }
        let tags = (
            lib.tag_mask(&settings.require_tags, true)?,
            lib.tag_mask(&settings.forbid_tags, false)?,
        );
        let searcher = Arc::new(Searcher::new(threads, lib.dims(), capacity)?);
        let legs = lib.legs();
        let dims = lib.dims();
        Ok(Crowd {
            lib,
            settings,
            searcher,
            ids: Vec::with_capacity(capacity),
            slot_of: Vec::with_capacity(capacity),
            goals: Vec::with_capacity(capacity),
            playback: Vec::with_capacity(capacity),
            bodies: Vec::with_capacity(capacity),
            search: Vec::with_capacity(capacity),
            feet: Vec::with_capacity(capacity * legs),
            poses: Vec::with_capacity(capacity),
            queries: Vec::with_capacity(capacity * dims),
            filters: Vec::with_capacity(capacity),
            pending: Vec::with_capacity(capacity),
            results: Vec::with_capacity(capacity),
            overdue: Vec::with_capacity(capacity),
            overdue_at: Vec::with_capacity(capacity),
            overdue_results: Vec::with_capacity(capacity),
            kernel: Kernel::best(),
            naive_scratch: Scratch::new(dims),
            tags,
            events: Vec::with_capacity(capacity * legs),
            ticks: 0,
            search_log: Vec::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The database and what the frame loop derives from it (an `Arc`: clone it to make
    /// another crowd on the same data).
    pub fn data(&self) -> &Arc<LocomotionData> {
        &self.lib
    }

    /// Number of characters.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The characters, in storage order (the order of every per-character slice).
    pub fn ids(&self) -> &[CharacterId] {
        &self.ids
    }

    /// The storage index of a character.
    pub fn index_of(&self, id: CharacterId) -> Option<usize> {
        self.slot_of
            .get(id.0 as usize)
            .filter(|&&s| s != u32::MAX)
            .map(|&s| s as usize)
    }

    /// Adds a character at the start of its goal's path, facing as the goal says. Its
    /// first frame searches (forced) for where to start playing.
    pub fn spawn(&mut self, goal: Goal) -> Result<CharacterId> {
        check_goal(&goal)?;
        let id = CharacterId(self.slot_of.len() as u32);
        self.slot_of.push(self.ids.len() as u32);
        self.ids.push(id);
        let start = goal.path.position(0.0);
        let yaw = facing_yaw(&goal, 0.0, start, 0.0);
        self.bodies.push(Body {
            s: 0.0,
            position: start,
            yaw: Spring {
                value: yaw,
                velocity: 0.0,
            },
            height: Spring {
                value: f32::NAN,
                velocity: 0.0,
            },
            scale: Spring {
                value: 1.0,
                velocity: 0.0,
            },
            clip_speed: Spring {
                value: f32::NAN,
                velocity: 0.0,
            },
            scale_now: 1.0,
            held_scale: 1.0,
            fresh: true,
            unpicked: true,
            ..Body::default()
        });
        self.goals.push(goal);
        self.playback.push(Playback::default());
        self.search.push(SearchSlot {
            repath: true,
            // Staggered (golden-ratio sequence), so characters spawned together do not all
            // search in the same frames.
            stagger: -(id.0 as f32 * 0.618_034).fract() * self.settings.search_interval,
            continue_cost: f32::INFINITY,
            ..SearchSlot::default()
        });
        self.feet
            .extend(std::iter::repeat_n(Foot::default(), self.lib.legs()));
        self.poses.push(PoseBuffers::new(self.lib.max_joints()));
        self.queries
            .extend(std::iter::repeat_n(0.0, self.lib.dims()));
        self.filters.push(Filter::default());
        Ok(id)
    }

    /// Removes a character (the last one takes its storage index).
    pub fn remove(&mut self, id: CharacterId) -> bool {
        let Some(i) = self.index_of(id) else {
            return false;
        };
        let last = self.ids.len() - 1;
        let (legs, dims) = (self.lib.legs(), self.lib.dims());
        self.ids.swap_remove(i);
        self.goals.swap_remove(i);
        self.playback.swap_remove(i);
        self.bodies.swap_remove(i);
        self.search.swap_remove(i);
        self.poses.swap_remove(i);
        self.filters.swap_remove(i);
        for k in 0..legs {
            self.feet.swap(i * legs + k, last * legs + k);
        }
        self.feet.truncate(last * legs);
        for k in 0..dims {
            self.queries.swap(i * dims + k, last * dims + k);
        }
        self.queries.truncate(last * dims);
        self.slot_of[id.0 as usize] = u32::MAX;
        if i < last {
            self.slot_of[self.ids[i].0 as usize] = i as u32;
        }
        true
    }

    /// Replaces a character's goal. The character joins the new path at the point nearest
    /// to it (the jump is blended out) and searches again.
    pub fn set_goal(&mut self, id: CharacterId, goal: Goal) -> Result<()> {
        let i = self
            .index_of(id)
            .ok_or_else(|| Error::InvalidArgument(format!("no character {}", id.0)))?;
        check_goal(&goal)?;
        let b = &mut self.bodies[i];
        let here = b.position;
        let s = goal.path.closest(here);
        let there = goal.path.position(s);
        let jump = Vec3::new(here.x - there.x, 0.0, here.z - there.z);
        if jump.is_finite() {
            // Where it stands now stays where it stands: the offset takes the whole gap.
            b.offset.offset = jump;
            b.offset.velocity = Vec3::ZERO;
        }
        b.s = s;
        b.arrived = false;
        b.at_goal = 0.0;
        self.goals[i] = goal;
        self.search[i].repath = true;
        self.search[i].relax = relax::NONE;
        Ok(())
    }

    /// Steers character `id` by a stick for the next `dt` seconds, without forcing a search:
    /// its velocity eases toward the stick's by a critically damped spring
    /// ([`STICK_HALFLIFE`]), and its goal becomes the path that spring predicts over the
    /// next [`STICK_HORIZON`] seconds, with the stick's speed and facing (call it every
    /// frame before [`Crowd::update`]). Footstep prediction, stride retargeting and the
    /// searches work on that path as on any other. No allocation once the path's storage
    /// has grown. An error for a stale id or a stick that is not finite.
    pub fn steer(&mut self, id: CharacterId, stick: Stick, dt: f32) -> Result<()> {
        let i = self
            .index_of(id)
            .ok_or_else(|| Error::InvalidArgument(format!("no character {}", id.0)))?;
        let want = Vec3::new(stick.velocity.x, 0.0, stick.velocity.z);
        if !want.is_finite() || stick.facing.is_some_and(|f| !f.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "the stick must be finite, got {stick:?}"
            )));
        }
        let b = &mut self.bodies[i];
        if !(b.stick.value.is_finite() && b.stick.velocity.is_finite()) {
            b.stick = Spring::default();
        }
        b.stick.update(want, STICK_HALFLIFE, dt.max(0.0));
        // The spring's path from where the character stands (Holden's closed form).
        let (x0, v0, a0) = (b.position, b.stick.value, b.stick.velocity);
        let y = crate::runtime::spring::damping(STICK_HALFLIFE);
        let (j0, j1) = (v0 - want, a0 + (v0 - want) * y);
        let mut points = [Vec3::ZERO; STICK_SAMPLES + 1];
        for (k, p) in points.iter_mut().enumerate() {
            let t = STICK_HORIZON * k as f32 / STICK_SAMPLES as f32;
            let e = (-y * t).exp();
            *p = x0 + want * t + (j1 / (y * y) + j0 / y) + (-j1 / (y * y) - (j0 + j1 * t) / y) * e;
        }
        let goal = &mut self.goals[i];
        goal.path.set_polyline(&points)?;
        goal.speed = want.length();
        goal.facing = match stick.facing {
            Some(yaw) => super::Facing::Direction(yaw),
            None => super::Facing::Path,
        };
        goal.stop_at_end = false;
        b.s = 0.0;
        b.arrived = false;
        b.at_goal = 0.0;
        b.offset.offset = Vec3::new(x0.x - points[0].x, 0.0, x0.z - points[0].z);
        b.offset.velocity = Vec3::ZERO;
        Ok(())
    }

    /// Moves a character at once (no blend): its feet are placed afresh under it.
    pub fn teleport(&mut self, id: CharacterId, position: Vec3, yaw: f32) -> Result<()> {
        let i = self
            .index_of(id)
            .ok_or_else(|| Error::InvalidArgument(format!("no character {}", id.0)))?;
        if !(position.is_finite() && yaw.is_finite()) {
            return Err(Error::InvalidArgument(
                "teleport target must be finite".into(),
            ));
        }
        let b = &mut self.bodies[i];
        b.s = self.goals[i].path.closest(position);
        b.position = position;
        b.offset = Inertializer::default();
        let p = self.goals[i].path.position(b.s);
        b.offset.offset = Vec3::new(position.x - p.x, 0.0, position.z - p.z);
        b.yaw = Spring {
            value: yaw,
            velocity: 0.0,
        };
        b.height.value = f32::NAN;
        b.fresh = true;
        b.unpicked = true;
        b.arrived = false;
        b.at_goal = 0.0;
        let legs = self.lib.legs();
        for f in &mut self.feet[i * legs..(i + 1) * legs] {
            f.initialised = false;
        }
        self.poses[i].clear_offsets();
        self.search[i].repath = true;
        Ok(())
    }

    /// The root position of character `id` (the ground point under the root, world);
    /// `None` for an id that was removed (or never spawned). Every per-character getter
    /// answers a stale id so.
    pub fn position(&self, id: CharacterId) -> Option<Vec3> {
        Some(self.bodies[self.index_of(id)?].position)
    }

    /// Its facing, radians about +Y (0 faces +Z).
    pub fn yaw(&self, id: CharacterId) -> Option<f32> {
        Some(self.bodies[self.index_of(id)?].yaw.value)
    }

    /// The distance it has travelled along its path.
    pub fn path_distance(&self, id: CharacterId) -> Option<f32> {
        Some(self.bodies[self.index_of(id)?].s)
    }

    /// Whether it has stopped at its path's end.
    pub fn arrived(&self, id: CharacterId) -> Option<bool> {
        Some(self.bodies[self.index_of(id)?].arrived)
    }

    /// Its goal.
    pub fn goal(&self, id: CharacterId) -> Option<&Goal> {
        Some(&self.goals[self.index_of(id)?])
    }

    /// The database frame it plays (global).
    pub fn frame(&self, id: CharacterId) -> Option<u32> {
        Some(self.playback[self.index_of(id)?].frame)
    }

    /// Its feet.
    pub fn feet(&self, id: CharacterId) -> Option<impl ExactSizeIterator<Item = &FootOutput> + '_> {
        let i = self.index_of(id)?;
        let legs = self.lib.legs();
        Some(self.feet[i * legs..(i + 1) * legs].iter().map(|f| &f.out))
    }

    /// Its world joint positions after IK (empty unless `Settings::joints`).
    pub fn joints(&self, id: CharacterId) -> Option<&[Vec3]> {
        let p = &self.poses[self.index_of(id)?];
        Some(&p.world[..p.joints])
    }

    /// Its world joint rotations after IK (empty unless `Settings::joints`).
    pub fn joint_rotations(&self, id: CharacterId) -> Option<&[Quat]> {
        let p = &self.poses[self.index_of(id)?];
        Some(&p.world_rot[..p.joints])
    }

    /// The pose of character `id` after IK as a skinned mesh wants it, written into the
    /// caller's buffers (at least [`LocomotionData::max_joints`] long; nothing is allocated):
    /// per joint, in the joint order of its skeleton ([`Crowd::skeleton`], the database
    /// schema's `skeletons[s].joints`), the rotation and translation relative to its parent
    /// (a root joint: relative to the character, whose transform is [`Crowd::position`]
    /// and [`Crowd::yaw`]). Metres, Y up, right-handed, the skeleton's own joint frames and
    /// rest offsets (its bind pose is the schema's offsets with identity rotations). Returns
    /// the joint count; an error for a stale id, buffers too short, or a crowd without
    /// `Settings::joints`.
    pub fn local_pose(
        &self,
        id: CharacterId,
        rotations: &mut [Quat],
        translations: &mut [Vec3],
    ) -> Result<usize> {
        let (i, n) = self.posed_joints(id, rotations.len().min(translations.len()))?;
        let p = &self.poses[i];
        let parents = &self.lib.skeletons[self.skeleton_at(i)].parents;
        let root = yaw_quat(self.bodies[i].yaw.value);
        let origin = self.bodies[i].position;
        for j in 0..n {
            let (parent_rot, parent_pos) = match parents[j] {
                Some(q) => (p.world_rot[q], p.world[q]),
                None => (root, origin),
            };
            let inv = parent_rot.inverse();
            rotations[j] = (inv * p.world_rot[j]).normalize();
            translations[j] = inv * (p.world[j] - parent_pos);
        }
        Ok(n)
    }

    /// The pose of character `id` after IK in character space (relative to
    /// [`Crowd::position`] and [`Crowd::yaw`]): every joint's rotation and position, as
    /// [`Crowd::local_pose`] writes them (same order, buffers, units and errors).
    pub fn model_pose(
        &self,
        id: CharacterId,
        rotations: &mut [Quat],
        positions: &mut [Vec3],
    ) -> Result<usize> {
        let (i, n) = self.posed_joints(id, rotations.len().min(positions.len()))?;
        let p = &self.poses[i];
        let inv = yaw_quat(self.bodies[i].yaw.value).inverse();
        let origin = self.bodies[i].position;
        for j in 0..n {
            rotations[j] = (inv * p.world_rot[j]).normalize();
            positions[j] = inv * (p.world[j] - origin);
        }
        Ok(n)
    }

    /// The storage index and joint count of character `id`'s pose, checked against the
    /// buffers' length and the settings.
    fn posed_joints(&self, id: CharacterId, room: usize) -> Result<(usize, usize)> {
        let Some(i) = self.index_of(id) else {
            return Err(Error::InvalidArgument(format!(
                "no character {id:?} in the crowd"
            )));
        };
        let p = &self.poses[i];
        if !self.settings.joints || p.joints == 0 {
            return Err(Error::InvalidArgument(
                "the crowd computes no full pose: Settings::joints is off".into(),
            ));
        }
        if room < p.joints {
            return Err(Error::InvalidArgument(format!(
                "pose buffers of {room} joints for a skeleton of {}",
                p.joints
            )));
        }
        Ok((i, p.joints))
    }

    /// Transitions character `id` has made since it was spawned.
    pub fn transitions(&self, id: CharacterId) -> Option<u32> {
        Some(self.search[self.index_of(id)?].transitions)
    }

    /// The skeleton (index into the schema) character `id` is drawn with now.
    pub fn skeleton(&self, id: CharacterId) -> Option<usize> {
        Some(self.skeleton_at(self.index_of(id)?))
    }

    fn skeleton_at(&self, i: usize) -> usize {
        self.lib.clip_span(self.playback[i].clip as usize).skeleton
    }

    /// Mean trajectory error (metres, at the schema's distance samples) of the frames the
    /// searches of character `id` chose, and how many searches there were.
    pub fn trajectory_error(&self, id: CharacterId) -> Option<(f64, u32)> {
        let s = &self.search[self.index_of(id)?];
        Some((
            if s.searches > 0 {
                s.trajectory_error / s.searches as f64
            } else {
                0.0
            },
            s.searches,
        ))
    }

    /// Footsteps that landed in the last frame.
    pub fn events(&self) -> &[FootstepEvent] {
        &self.events
    }

    /// The searches of the last frame, recorded with `Settings::debug` (empty otherwise):
    /// the query's outcome, the chosen frame's cost by feature group against continuing,
    /// the runners-up and the filter. Recording allocates and scans the database per
    /// search: for debugging, not for shipping.
    pub fn searches(&self) -> &[SearchRecord] {
        &self.search_log
    }

    /// Runs one frame of `dt` seconds for every character over `ground`, with the searches
    /// inside `budget`. A non-finite or negative `dt` counts as 0 (nothing moves; outputs
    /// are recomputed); steps longer than 0.25 s are cut to 0.25 s.
    pub fn update(&mut self, dt: f32, ground: &dyn Ground, budget: Budget) -> FrameStats {
        if self.ids.len() >= PARALLEL_FROM {
            // One hand-over to the pool per frame: every phase runs inside it.
            let pool = Arc::clone(&self.searcher);
            pool.install(|| self.run_frame(dt, ground, budget))
        } else {
            self.run_frame(dt, ground, budget)
        }
    }

    fn run_frame(&mut self, dt: f32, ground: &dyn Ground, budget: Budget) -> FrameStats {
        let dt = if dt.is_finite() && dt > 0.0 {
            dt.min(0.25)
        } else {
            0.0
        };
        self.ticks += 1;
        self.search_log.clear();
        let lib = &self.lib;
        let settings = &self.settings;
        let tags = self.tags;
        let legs = lib.legs();
        let dims = lib.dims();
        let n = self.ids.len();

        // 1. Playback, root motion along the path, facing; who searches, and the queries.
        {
            let goals = &self.goals;
            let (playback, bodies, search) =
                (&mut self.playback, &mut self.bodies, &mut self.search);
            let (queries, filters) = (&mut self.queries, &mut self.filters);
            type Row<'r> = (
                (
                    (
                        ((&'r mut Playback, &'r mut Body), &'r mut SearchSlot),
                        &'r mut [f32],
                    ),
                    &'r mut Filter,
                ),
                &'r Goal,
            );
            let one = |(((((pb, body), ss), q), filter), goal): Row| {
                advance(lib, settings, dt, ground, goal, pb, body);
                decide(lib, settings, dt, pb, body, ss, tags.1);
                if ss.wants {
                    build_query(lib, settings, goal, pb, body, ss, q, filter);
                    filter.require_tags |= tags.0;
                    filter.forbid_tags |= tags.1;
                    (ss.continue_cost, ss.bounded) =
                        continuing(lib, settings, goal, pb, body, ss, q, tags.1);
                }
            };
            if n < PARALLEL_FROM {
                // Too few to share (and not inside the pool): waking it would cost more
                // than the work.
                playback
                    .iter_mut()
                    .zip(bodies.iter_mut())
                    .zip(search.iter_mut())
                    .zip(queries.chunks_mut(dims))
                    .zip(filters.iter_mut())
                    .zip(goals.iter())
                    .for_each(one);
            } else {
                playback
                    .par_iter_mut()
                    .zip(bodies.par_iter_mut())
                    .zip(search.par_iter_mut())
                    .zip(queries.par_chunks_mut(dims))
                    .zip(filters.par_iter_mut())
                    .zip(goals.par_iter())
                    .for_each(one);
            }
        }

        // 2. One batch of searches; transitions.
        self.pending.clear();
        for (i, ss) in self.search.iter().enumerate() {
            if ss.wants {
                self.pending.push(i as u32);
            }
        }
        self.results.clear();
        self.results
            .resize(self.pending.len(), SearchResult::Deferred);
        let mut stats = FrameStats {
            characters: n,
            requests: self.pending.len(),
            ..FrameStats::default()
        };
        let view = PendingView {
            pending: &self.pending,
            queries: &self.queries,
            filters: &self.filters,
            playback: &self.playback,
            search: &self.search,
            multipliers: lib.multipliers(settings.samples),
            dims,
            transition_cost: settings.transition_cost,
        };
        if settings.strategy == SearchStrategy::NaiveBruteForce {
            for (k, r) in self.results.iter_mut().enumerate() {
                *r = brute_force(
                    &lib.db,
                    self.kernel,
                    &view.get(k).query,
                    &mut self.naive_scratch,
                );
            }
        } else if !self.pending.is_empty() {
            let b = self
                .searcher
                .search_batch(&lib.db, &view, &mut self.results, budget);
            stats.blocks = b.blocks;
            // The wait is bounded: requests that would wait past `max_wait` run now, whatever
            // the budget (there are few: deferred ones are first in line next frame).
            self.overdue.clear();
            self.overdue_at.clear();
            for (k, &c) in self.pending.iter().enumerate() {
                if self.results[k] == SearchResult::Deferred
                    && self.search[c as usize].waited >= settings.max_wait
                {
                    self.overdue.push(c);
                    self.overdue_at.push(k as u32);
                }
            }
            if !self.overdue.is_empty() {
                let view = PendingView {
                    pending: &self.overdue,
                    ..view
                };
                self.overdue_results.clear();
                self.overdue_results
                    .resize(self.overdue.len(), SearchResult::Deferred);
                let b = self.searcher.search_batch(
                    &lib.db,
                    &view,
                    &mut self.overdue_results,
                    Budget::Unlimited,
                );
                stats.blocks += b.blocks;
                stats.overdue = self.overdue.len();
                for (r, &k) in self.overdue_results.iter().zip(&self.overdue_at) {
                    self.results[k as usize] = *r;
                }
            }
        }
        for (k, &c) in self.pending.iter().enumerate() {
            let c = c as usize;
            let ss = &mut self.search[c];
            stats.longest_wait = stats.longest_wait.max(ss.waited);
            stats.forced += usize::from(ss.forced);
            let result = self.results[k];
            let (playing, forced, waited, relaxed) =
                (self.playback[c].frame, ss.forced, ss.waited, ss.relax);
            let mut outcome = SearchOutcome::Deferred;
            match result {
                SearchResult::Deferred => {
                    stats.deferred += 1;
                    ss.waited += 1;
                }
                SearchResult::Found { best, exact } => {
                    if exact {
                        stats.searched += 1;
                    } else {
                        stats.approximate += 1;
                    }
                    ss.relax = relax::NONE;
                    ss.searches += 1;
                    ss.trajectory_error +=
                        trajectory_error(lib, &self.queries[c * dims..(c + 1) * dims], best.frame)
                            as f64;
                    let pb = &mut self.playback[c];
                    let body = &mut self.bodies[c];
                    // (Its first pick, even if its first search was deferred.)
                    body.first_pick = std::mem::take(&mut body.unpicked);
                    let far = best.frame.abs_diff(pb.frame) > 1;
                    // Continuing wins ties.
                    let keep = ss.continue_cost <= best.cost;
                    outcome = if body.fresh {
                        SearchOutcome::First
                    } else if !far {
                        SearchOutcome::SameFrame
                    } else if keep {
                        SearchOutcome::ContinuingCheaper
                    } else {
                        SearchOutcome::Transition
                    };
                    if (body.fresh || (far && !keep))
                        && let Some((clip, local)) = lib.db.clip_of_frame(best.frame as usize)
                    {
                        pb.clip = clip as u32;
                        pb.time = local as f32;
                        pb.frame = best.frame;
                        pb.ended = false;
                        body.transitioned = !body.fresh;
                        stats.transitions += usize::from(!body.fresh);
                        ss.transitions += u32::from(!body.fresh);
                        ss.dwell = 0.0;
                    }
                }
                SearchResult::NoMatch { exact } if ss.bounded => {
                    // Nothing beats continuing: the character keeps playing its clip (as
                    // after a match that does not beat it; no filter needs relaxing).
                    if exact {
                        stats.searched += 1;
                    } else {
                        stats.approximate += 1;
                    }
                    outcome = SearchOutcome::NothingCheaper;
                    ss.relax = relax::NONE;
                    ss.searches += 1;
                    let pb = &self.playback[c];
                    ss.trajectory_error +=
                        trajectory_error(lib, &self.queries[c * dims..(c + 1) * dims], pb.frame)
                            as f64;
                }
                SearchResult::NoMatch { exact } => {
                    if exact {
                        stats.searched += 1;
                    } else {
                        stats.approximate += 1;
                    }
                    stats.no_match += 1;
                    ss.relax = (ss.relax + 1).min(relax::ALL);
                    outcome = SearchOutcome::NoMatch;
                }
                SearchResult::InvalidQuery => {
                    stats.no_match += 1;
                    ss.relax = relax::ALL;
                    outcome = SearchOutcome::InvalidQuery;
                }
            }
            if settings.debug {
                let query = &self.queries[c * dims..(c + 1) * dims];
                let m = lib.multipliers(settings.samples);
                let traj = match settings.samples {
                    TrajectorySamples::Distance => lib.trajectory.clone(),
                    TrajectorySamples::Time => lib.time.clone(),
                };
                let (chosen, cost, exact) = match result {
                    SearchResult::Found { best, exact } => (Some(best.frame), best.cost, exact),
                    SearchResult::NoMatch { exact } => (None, f32::INFINITY, exact),
                    _ => (None, f32::INFINITY, false),
                };
                self.search_log.push(SearchRecord {
                    tick: self.ticks,
                    character: self.ids[c].0,
                    playing,
                    forced,
                    waited,
                    relaxed,
                    outcome,
                    chosen,
                    cost,
                    continue_cost: ss.continue_cost,
                    exact,
                    groups: debug::group_costs(lib, query, m, chosen, playing),
                    candidates: debug::candidates(
                        lib,
                        query,
                        m,
                        &self.filters[c],
                        playing,
                        settings.transition_cost,
                    ),
                    filter: debug::describe(&self.filters[c]),
                    desired: debug::trajectory(lib, traj.clone(), |d| query[d]),
                    matched: chosen.map_or_else(Vec::new, |f| {
                        debug::trajectory(lib, traj.clone(), |d| lib.db.feature(f as usize, d))
                    }),
                    query: query.to_vec(),
                });
            }
            if result == SearchResult::Deferred {
                continue;
            }
            ss.timer = if ss.searches <= 1 { ss.stagger } else { 0.0 };
            ss.waited = 0;
            ss.repath = false;
        }

        // 3. Feet: prediction, retargeting; pose and IK.
        {
            let goals = &self.goals;
            let (playback, bodies) = (&self.playback, &mut self.bodies);
            let (feet, poses) = (&mut self.feet, &mut self.poses);
            type Row<'r> = (
                (
                    ((&'r Playback, &'r mut Body), &'r mut [Foot]),
                    &'r mut PoseBuffers,
                ),
                &'r Goal,
            );
            let one = |((((pb, body), feet), pose), goal): Row| {
                update_character(lib, settings, dt, ground, goal, pb, body, feet, pose);
            };
            if n < PARALLEL_FROM {
                playback
                    .iter()
                    .zip(bodies.iter_mut())
                    .zip(feet.chunks_mut(legs))
                    .zip(poses.iter_mut())
                    .zip(goals.iter())
                    .for_each(one);
            } else {
                playback
                    .par_iter()
                    .zip(bodies.par_iter_mut())
                    .zip(feet.par_chunks_mut(legs))
                    .zip(poses.par_iter_mut())
                    .zip(goals.par_iter())
                    .for_each(one);
            }
        }
        self.events.clear();
        for (i, &id) in self.ids.iter().enumerate() {
            for (k, f) in self.feet[i * legs..(i + 1) * legs].iter_mut().enumerate() {
                if let Some(l) = f.event.take() {
                    self.events.push(FootstepEvent {
                        character: id,
                        foot: k as u8,
                        landed: l.at,
                        predicted: l.predicted,
                        interrupted: l.interrupted,
                        corrective: l.corrective,
                    });
                }
            }
        }
        stats
    }
}

/// How fast a steered character's velocity follows its stick: the half-life of the
/// critically damped spring, seconds.
pub const STICK_HALFLIFE: f32 = 0.2;

/// How far ahead a stick's path is predicted, seconds.
pub const STICK_HORIZON: f32 = 2.0;

/// Points of a stick's predicted path after the first.
const STICK_SAMPLES: usize = 16;

/// A goal the frame loop can follow: a finite, non-negative speed and a finite facing.
fn check_goal(goal: &Goal) -> Result<()> {
    if !goal.speed.is_finite() || goal.speed < 0.0 {
        return Err(Error::InvalidArgument(format!(
            "desired speed must be finite and not negative, got {}",
            goal.speed
        )));
    }
    match goal.facing {
        super::Facing::Target(t) if !t.is_finite() => Err(Error::InvalidArgument(format!(
            "the facing target must be finite, got {t}"
        ))),
        super::Facing::PathOffset(a) if !a.is_finite() => Err(Error::InvalidArgument(format!(
            "the facing offset must be finite, got {a}"
        ))),
        super::Facing::Direction(a) if !a.is_finite() => Err(Error::InvalidArgument(format!(
            "the facing direction must be finite, got {a}"
        ))),
        _ => Ok(()),
    }
}
