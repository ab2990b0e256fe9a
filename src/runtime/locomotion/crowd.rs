//! The crowd: characters as arrays of components, and the frame that updates them all.

use std::sync::Arc;

use glam::{Quat, Vec3};
use rayon::prelude::*;

use super::library::{ClipSpan, Library};
use super::{Facing, Goal, Mode, SearchStrategy, Settings};
use crate::anim::rotation::{heading_of, wrap_angle, yaw_quat};
use crate::anim::stride::{Footstep, TrajectorySample, flags as sflags, rebuild_footbase};
use crate::db::format::frame_flags;
use crate::error::{Error, Result};
use crate::runtime::ground::Ground;
use crate::runtime::ik::solve_two_bone;
use crate::runtime::spring::{Decay, Inertializer, Spring};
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
    /// in this stride, e.g. right after a spawn or teleport).
    pub predicted: Option<Vec3>,
    /// Whether a transition to another clip happened between lift-off and landing (the
    /// prediction at lift-off was made from the clip before it).
    pub interrupted: bool,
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

#[derive(Debug, Clone, Copy, Default)]
struct Playback {
    clip: u32,
    /// Local fractional frame.
    time: f32,
    /// Global frame at `floor(time)`.
    frame: u32,
    ended: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Body {
    /// Distance along the path.
    s: f32,
    /// Root on the ground (world); y is the damped ground height.
    position: Vec3,
    yaw: Spring<f32>,
    height: Spring<f32>,
    /// Hides the jump of a re-path.
    offset: Inertializer,
    scale: Spring<f32>,
    /// The scale in use: `scale` taken over when a foot plants.
    held_scale: f32,
    clip_speed: Spring<f32>,
    /// The root-motion scale used this frame.
    scale_now: f32,
    drop: Spring<f32>,
    arrived: bool,
    transitioned: bool,
    fresh: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct SearchSlot {
    timer: f32,
    /// Start of the timer after the first search (spreads searches over frames).
    stagger: f32,
    waited: u32,
    repath: bool,
    relax: u8,
    wants: bool,
    forced: bool,
    trajectory_error: f64,
    searches: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Foot {
    prev: Footstep,
    next: Footstep,
    stride: u32,
    was_planted_prev: bool,
    landed: bool,
    lifted: bool,
    predicted_at_liftoff: Vec3,
    height: Spring<f32>,
    normal: Spring<Vec3>,
    blend: Inertializer,
    initialised: bool,
    out: FootOutput,
    interrupted: bool,
    event: Option<(Vec3, Option<Vec3>, bool)>,
}

/// Per-character pose buffers (allocated at spawn).
#[derive(Debug, Clone, Default)]
struct PoseBuffers {
    rot: Vec<Quat>,
    pos: Vec<Vec3>,
    rot_b: Vec<Quat>,
    pos_b: Vec<Vec3>,
    global_rot: Vec<Quat>,
    /// Character-space joint positions (after the blend offsets).
    cs: Vec<Vec3>,
    offsets: Vec<Spring<Vec3>>,
    world: Vec<Vec3>,
    joints: usize,
}

/// Characters of one database, stored as arrays of components, updated together.
pub struct Crowd<'db> {
    lib: Library<'db>,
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
    events: Vec<FootstepEvent>,
}

impl std::fmt::Debug for Crowd<'_> {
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
            },
            forced: self.search[c].forced,
            waited: self.search[c].waited,
        }
    }
}

impl<'db> Crowd<'db> {
    /// A crowd on `threads` worker threads (a dedicated pool), with room for `capacity`
    /// characters before its arrays grow.
    pub fn new(
        lib: Library<'db>,
        settings: Settings,
        threads: usize,
        capacity: usize,
    ) -> Result<Crowd<'db>> {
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
            events: Vec::with_capacity(capacity * legs),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The database view.
    pub fn library(&self) -> &Library<'db> {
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
        if !goal.speed.is_finite() || goal.speed < 0.0 {
            return Err(Error::InvalidArgument(format!(
                "desired speed must be finite and not negative, got {}",
                goal.speed
            )));
        }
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
            ..Body::default()
        });
        self.goals.push(goal);
        self.playback.push(Playback::default());
        self.search.push(SearchSlot {
            repath: true,
            // Staggered (golden-ratio sequence), so characters spawned together do not all
            // search in the same frames.
            stagger: -(id.0 as f32 * 0.618_034).fract() * self.settings.search_interval,
            ..SearchSlot::default()
        });
        self.feet
            .extend(std::iter::repeat_n(Foot::default(), self.lib.legs()));
        let j = self.lib.max_joints();
        self.poses.push(PoseBuffers {
            rot: vec![Quat::IDENTITY; j],
            pos: vec![Vec3::ZERO; j],
            rot_b: vec![Quat::IDENTITY; j],
            pos_b: vec![Vec3::ZERO; j],
            global_rot: vec![Quat::IDENTITY; j],
            cs: vec![Vec3::ZERO; j],
            offsets: vec![Spring::default(); j],
            world: vec![Vec3::ZERO; j],
            joints: 0,
        });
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
        if !goal.speed.is_finite() || goal.speed < 0.0 {
            return Err(Error::InvalidArgument(format!(
                "desired speed must be finite and not negative, got {}",
                goal.speed
            )));
        }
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
        self.goals[i] = goal;
        self.search[i].repath = true;
        self.search[i].relax = 0;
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
        b.arrived = false;
        let legs = self.lib.legs();
        for f in &mut self.feet[i * legs..(i + 1) * legs] {
            f.initialised = false;
        }
        for o in &mut self.poses[i].offsets {
            *o = Spring::default();
        }
        self.search[i].repath = true;
        Ok(())
    }

    /// Root positions (ground point under the root, world), in storage order.
    pub fn position(&self, i: usize) -> Vec3 {
        self.bodies[i].position
    }

    /// Facing of character `i`.
    pub fn yaw(&self, i: usize) -> f32 {
        self.bodies[i].yaw.value
    }

    /// Distance travelled along the path by character `i`.
    pub fn path_distance(&self, i: usize) -> f32 {
        self.bodies[i].s
    }

    /// Whether character `i` has stopped at its path's end.
    pub fn arrived(&self, i: usize) -> bool {
        self.bodies[i].arrived
    }

    /// The goal of character `i`.
    pub fn goal(&self, i: usize) -> &Goal {
        &self.goals[i]
    }

    /// The frame character `i` plays (global).
    pub fn frame(&self, i: usize) -> u32 {
        self.playback[i].frame
    }

    /// The feet of character `i`.
    pub fn feet(&self, i: usize) -> impl ExactSizeIterator<Item = &FootOutput> + '_ {
        let legs = self.lib.legs();
        self.feet[i * legs..(i + 1) * legs].iter().map(|f| &f.out)
    }

    /// World joint positions of character `i` (empty unless `Settings::joints`).
    pub fn joints(&self, i: usize) -> &[Vec3] {
        let p = &self.poses[i];
        &p.world[..p.joints]
    }

    /// The skeleton (index into the schema) character `i` is drawn with now.
    pub fn skeleton(&self, i: usize) -> usize {
        self.lib.clip_span(self.playback[i].clip as usize).skeleton
    }

    /// Mean trajectory error (metres, at the schema's distance samples) of the frames the
    /// searches of character `i` chose, and how many searches there were.
    pub fn trajectory_error(&self, i: usize) -> (f64, u32) {
        let s = &self.search[i];
        (
            if s.searches > 0 {
                s.trajectory_error / s.searches as f64
            } else {
                0.0
            },
            s.searches,
        )
    }

    /// Footsteps that landed in the last frame.
    pub fn events(&self) -> &[FootstepEvent] {
        &self.events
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
        let lib = &self.lib;
        let settings = &self.settings;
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
                decide(lib, settings, dt, goal, pb, body, ss);
                if ss.wants {
                    build_query(lib, settings, goal, pb, body, ss, q, filter);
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
        if settings.strategy == SearchStrategy::NaiveBruteForce {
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
            for (k, r) in self.results.iter_mut().enumerate() {
                *r = brute_force(
                    lib.db,
                    self.kernel,
                    &view.get(k).query,
                    &mut self.naive_scratch,
                );
            }
        } else if !self.pending.is_empty() {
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
            let b = self
                .searcher
                .search_batch(lib.db, lib.index, &view, &mut self.results, budget);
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
                    lib.db,
                    lib.index,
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
            match result {
                SearchResult::Deferred => {
                    stats.deferred += 1;
                    ss.waited += 1;
                    continue;
                }
                SearchResult::Found { best, exact } => {
                    if exact {
                        stats.searched += 1;
                    } else {
                        stats.approximate += 1;
                    }
                    ss.relax = 0;
                    ss.searches += 1;
                    ss.trajectory_error +=
                        trajectory_error(lib, &self.queries[c * dims..(c + 1) * dims], best.frame)
                            as f64;
                    let pb = &mut self.playback[c];
                    let body = &mut self.bodies[c];
                    let far = best.frame.abs_diff(pb.frame) > 1;
                    // Continuing is allowed whatever the filter says of the frame playing
                    // now (a speed range must not cut a clip off mid-stride), unless its
                    // pace is far from the desired one.
                    let q = &self.queries[c * dims..(c + 1) * dims];
                    let speed = lib.db.speed()[pb.frame as usize];
                    let v = self.goals[c].speed;
                    let pace_ok = v <= 0.0 || (speed >= 0.5 * v && speed <= 2.0 * v + 0.3);
                    let ending = pb.ended
                        || lib.db.frame_flags()[pb.frame as usize] & frame_flags::END_ZONE != 0;
                    let keep = pace_ok
                        && !ending
                        && current_cost(lib, q, lib.multipliers(settings.samples), pb.frame)
                            <= best.cost;
                    if (body.fresh || (far && !keep))
                        && let Some((clip, local)) = lib.db.clip_of_frame(best.frame as usize)
                    {
                        pb.clip = clip as u32;
                        pb.time = local as f32;
                        pb.frame = best.frame;
                        pb.ended = false;
                        body.transitioned = !body.fresh;
                        stats.transitions += usize::from(!body.fresh);
                    }
                }
                SearchResult::NoMatch { exact } => {
                    if exact {
                        stats.searched += 1;
                    } else {
                        stats.approximate += 1;
                    }
                    stats.no_match += 1;
                    ss.relax = (ss.relax + 1).min(3);
                }
                SearchResult::InvalidQuery => {
                    stats.no_match += 1;
                    ss.relax = 3;
                }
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
                update_feet_and_pose(lib, settings, dt, ground, goal, pb, body, feet, pose);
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
                if let Some((landed, predicted, interrupted)) = f.event.take() {
                    self.events.push(FootstepEvent {
                        character: id,
                        foot: k as u8,
                        landed,
                        predicted,
                        interrupted,
                    });
                }
            }
        }
        stats
    }
}

/// The path point at distance `s`, continued straight past the end (as the database
/// extrapolates clips that end).
fn path_point(path: &crate::runtime::path::Path, s: f32) -> Vec3 {
    let len = path.length();
    if s <= len || len <= 0.0 {
        return path.position(s);
    }
    path.position(len) + path.tangent(len) * (s - len)
}

/// The yaw a character at distance `s` (at `position`) wants.
fn facing_yaw(goal: &Goal, s: f32, position: Vec3, current: f32) -> f32 {
    match goal.facing {
        Facing::Path => {
            if goal.path.length() < 1e-3 {
                current
            } else {
                goal.path.heading(s.min(goal.path.length()))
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

#[inline]
fn interp(col: &[f32], g0: usize, g1: usize, u: f32) -> f32 {
    let (a, b) = (col[g0], col[g1]);
    if a.is_finite() && b.is_finite() {
        a + (b - a) * u
    } else {
        a
    }
}

/// Playback and root motion along the path.
fn advance(
    lib: &Library,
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
            t -= span.frames as f32;
            let dist = lib.db.root_column(3);
            let last = span.first + span.frames - 1;
            let step = (dist[last] - dist[last - 1]).max(0.0);
            travelled = (dist[last] - old.distance).max(0.0)
                + step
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
    if !body.clip_speed.value.is_finite() {
        body.clip_speed.value = clip_speed;
    }
    body.clip_speed
        .update(clip_speed, settings.scale_halflife * 2.0, dt);
    let stop_scale = remaining / stop_before;
    let stopping = goal.stop_at_end
        && remaining <= settings.stop_radius
        && stop_before.is_finite()
        && stop_before > 1e-3
        && (settings.min_stop_scale..=settings.max_stop_scale).contains(&stop_scale);
    let mut k_goal = 1.0;
    let v = body.clip_speed.value;
    if v > 0.05 && goal.speed > 0.0 {
        k_goal = (goal.speed / v).clamp(settings.min_speed_scale, settings.max_speed_scale);
    }
    let hit = ground.raycast_down(body.position.x, body.position.z, body.position.y + 50.0);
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
    body.scale.update(k_goal, settings.scale_halflife, dt);
    // The scale changes only when a foot plants (or by much): a foot in the air then lands
    // where it was predicted to at lift-off.
    let planted_bits = |f: usize| (lib.db.frame_flags()[f] >> frame_flags::PLANTED_SHIFT) & 0xff;
    let new_plant = planted_bits(pb.frame as usize) & !planted_bits(g0) != 0;
    if new_plant
        || body.fresh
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
    if goal.stop_at_end
        && remaining < 0.005
        && (stop_after < 0.005 || clip_speed < lib.stop_speed.max(0.05))
    {
        body.arrived = true;
    }

    // Position on the path (plus the decaying re-path offset), height from the ground.
    body.offset.update(settings.blend_halflife * 2.0, dt);
    let p = goal.path.position(body.s) + body.offset.offset;
    let ground_h = ground
        .raycast_down(p.x, p.z, body.position.y.max(p.y) + 50.0)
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

/// Whether a character searches this frame.
fn decide(
    lib: &Library,
    settings: &Settings,
    dt: f32,
    goal: &Goal,
    pb: &Playback,
    body: &Body,
    ss: &mut SearchSlot,
) {
    let _ = goal;
    ss.timer += dt;
    let flags = lib.db.frame_flags()[pb.frame as usize];
    let planted = (flags >> frame_flags::PLANTED_SHIFT) & 0xff != 0;
    let end_zone = flags & frame_flags::END_ZONE != 0 || pb.ended;
    let must = body.fresh || (end_zone && !body.arrived) || ss.waited >= settings.max_wait;
    let may = planted && !body.arrived && (ss.timer >= settings.search_interval || ss.repath);
    ss.wants = must || may || (ss.repath && ss.waited > 0);
    ss.forced = must || ss.repath;
}

/// Fills the query and filter of a character from its path and current frame.
#[allow(clippy::too_many_arguments)]
fn build_query(
    lib: &Library,
    settings: &Settings,
    goal: &Goal,
    pb: &Playback,
    body: &Body,
    ss: &SearchSlot,
    q: &mut [f32],
    filter: &mut Filter,
) {
    let f = pb.frame as usize;
    let features = lib.db.features();
    for (d, v) in q.iter_mut().enumerate() {
        *v = features[d * lib.padded + f];
    }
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
                *v = features[d * lib.padded + f];
            }
        }
    }

    *filter = if ss.relax >= 3 {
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
    if ss.relax < 2 && planted != 0 && !body.fresh {
        // The same feet planted and the same feet swinging: the planted ones stay locked
        // and the swinging ones keep swinging toward a landing the new clip predicts.
        let all = (1u32 << lib.legs) - 1;
        filter.require_flags |= planted << frame_flags::PLANTED_SHIFT;
        filter.forbid_flags |= (all & !planted) << frame_flags::PLANTED_SHIFT;
    }
    if ss.relax < 1 {
        let remaining = goal.path.remaining(body.s);
        if goal.speed <= 0.0 || goal.path.length() < 1e-3 {
            filter.speed = 0.0..lib.stop_speed.max(0.05) * 2.0;
        } else if goal.stop_at_end && remaining <= settings.stop_radius {
            filter.stop_distance =
                remaining / settings.max_stop_scale..remaining / settings.min_stop_scale + 0.05;
        } else {
            let reach = if goal.stop_at_end {
                remaining.min(settings.stop_radius)
            } else {
                settings.stop_radius
            };
            filter.stop_distance = reach..f32::INFINITY;
            filter.speed = goal.speed * 0.75..goal.speed * 1.35 + 0.1;
        }
    }
}

/// The cost of continuing with `frame` (no transition cost).
fn current_cost(lib: &Library, query: &[f32], multipliers: &[f32], frame: u32) -> f32 {
    let features = lib.db.features();
    let mut cost = 0.0;
    for (d, (q, m)) in query.iter().zip(multipliers).enumerate() {
        let v = q - features[d * lib.padded + frame as usize];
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
fn trajectory_error(lib: &Library, query: &[f32], frame: u32) -> f32 {
    let mut sum = 0.0;
    let k = lib.distances.len();
    for i in 0..k {
        let (dx, dz) = (
            lib.trajectory.start + 2 * i,
            lib.trajectory.start + 2 * i + 1,
        );
        let raw = |d: usize, v: f32| {
            let f = lib.factor[d];
            if f != 0.0 { v / f + lib.mean[d] } else { 0.0 }
        };
        let (qx, qz) = (raw(dx, query[dx]), raw(dz, query[dz]));
        let (cx, cz) = (lib.raw(dx, frame as usize), lib.raw(dz, frame as usize));
        sum += ((qx - cx).powi(2) + (qz - cz).powi(2)).sqrt();
    }
    if k > 0 { sum / k as f32 } else { 0.0 }
}

/// The trajectory samples of `leg` at the two frames around a fractional time.
struct Samples {
    stride: usize,
    sample: TrajectorySample,
    stride1: usize,
    sample1: TrajectorySample,
    u: f32,
}

fn read_sample(lib: &Library, leg: usize, g: usize) -> (usize, TrajectorySample) {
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

fn sample_at(lib: &Library, span: &ClipSpan, leg: usize, t: f32) -> Samples {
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

fn lerp_footstep(a: Footstep, b: Footstep, u: f32) -> Footstep {
    Footstep {
        position: a.position.lerp(b.position, u),
        yaw: crate::anim::stride::lerp_angle(a.yaw, b.yaw, u),
    }
}

fn footstep(v: [zerocopy::little_endian::F32; 4]) -> Footstep {
    Footstep {
        position: Vec3::new(v[0].get(), v[1].get(), v[2].get()),
        yaw: v[3].get(),
    }
}

/// To the world from character space.
#[inline]
fn to_world(body: &Body, facing: Quat, drop: f32, p: Vec3) -> Vec3 {
    body.position + Vec3::new(0.0, -drop, 0.0) + facing * p
}

/// Feet (prediction and retargeting), then pose and IK, for one character.
#[allow(clippy::too_many_arguments)]
fn update_feet_and_pose(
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
    for j in 0..joints {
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
    let decay = Decay::new(settings.blend_halflife, dt);
    for j in 0..joints {
        let cs = inv * (pose.world[j] - root.position);
        let o = &mut pose.offsets[j];
        if transitioned {
            // Inertialization: the offset takes over the jump of every joint.
            o.value = pose.cs[j] - cs;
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
            let on_ground = |p: Vec3| {
                ground
                    .raycast_down(p.x, p.z, p.y + 50.0)
                    .map_or(p.y, |h| h.height)
            };
            if planted && foot.lifted && !foot.landed {
                // It lands as the clip changes: where it is now.
                let g = on_ground(here.position);
                foot.event = Some((
                    Vec3::new(here.position.x, g, here.position.z),
                    Some(foot.predicted_at_liftoff),
                    true,
                ));
            }
            if planted_prev {
                let g = on_ground(here.position);
                foot.prev = Footstep {
                    position: Vec3::new(here.position.x, g, here.position.z),
                    yaw: here.yaw,
                };
                foot.blend.offset = Vec3::new(0.0, here.position.y - g, 0.0);
                foot.blend.velocity = Vec3::ZERO;
                foot.landed = false;
            } else if planted_next {
                let g = on_ground(here.position);
                foot.next = Footstep {
                    position: Vec3::new(here.position.x, g, here.position.z),
                    yaw: here.yaw,
                };
                foot.blend.offset = Vec3::new(0.0, here.position.y - g, 0.0);
                foot.blend.velocity = Vec3::ZERO;
                foot.landed = true;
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
    for j in 0..joints {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::Database;
    use crate::offline::bake::{BakeConfig, bake_to_bytes};
    use crate::runtime::path::Path;
    use crate::search::SearchIndex;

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
        let db = Database::from_bytes(&bytes).unwrap();
        let index = SearchIndex::new(&db);
        let lib = Library::new(&db, &index).unwrap();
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
                    path: Path::polyline(&points).unwrap(),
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
                    let (want, got) = (
                        lib.raw(d, g),
                        lib.raw(d, g) - lib.raw(d, g) + {
                            let f = lib.factor[d];
                            q[d] / f + lib.mean[d]
                        },
                    );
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
