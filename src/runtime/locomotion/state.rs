//! The per-character components a crowd stores in its arrays.

use glam::{Quat, Vec3};

use super::crowd::FootOutput;
use crate::anim::stride::Footstep;
use crate::runtime::spring::{Inertializer, Spring};

/// What a character plays.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Playback {
    /// Clip index.
    pub(super) clip: u32,
    /// Local fractional frame.
    pub(super) time: f32,
    /// Global frame at `floor(time)`.
    pub(super) frame: u32,
    /// A one-shot clip reached its last frame this frame.
    pub(super) ended: bool,
}

/// Where a character is and how it moves.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Body {
    /// Distance along the path.
    pub(super) s: f32,
    /// Root on the ground (world); y is the damped ground height.
    pub(super) position: Vec3,
    /// Facing (unwrapped) and its rate.
    pub(super) yaw: Spring<f32>,
    /// Damped ground height under the root.
    pub(super) height: Spring<f32>,
    /// Hides the jump of a re-path.
    pub(super) offset: Inertializer,
    /// The root-motion scale the speed control asks for.
    pub(super) scale: Spring<f32>,
    /// The scale in use: `scale` taken over when a foot plants.
    pub(super) held_scale: f32,
    /// The playing clip's root speed, smoothed.
    pub(super) clip_speed: Spring<f32>,
    /// The root-motion scale used this frame.
    pub(super) scale_now: f32,
    /// The first clip was picked: the speed control starts at the scale it asks for
    /// (not at 1, which a first step would otherwise leave in mid-stride).
    pub(super) first_pick: bool,
    /// Spawned or teleported and no search has found a clip for it yet (its first search
    /// may be deferred or find nothing: it is then no longer `fresh`).
    pub(super) unpicked: bool,
    /// How far the pelvis is lowered so every IK target stays in reach.
    pub(super) drop: Spring<f32>,
    /// Stopped at the end of its path (holds its pose).
    pub(super) arrived: bool,
    /// Seconds spent at the path's end, told to stop, without having arrived.
    pub(super) at_goal: f32,
    /// A transition started this frame (feet and pose re-base).
    pub(super) transitioned: bool,
    /// Spawned or teleported and not yet placed.
    pub(super) fresh: bool,
    /// Steered by a stick: the velocity it is easing toward the stick's (value) and the
    /// rate it changes at (velocity).
    pub(super) stick: Spring<Vec3>,
}

/// A character's motion-matching state.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SearchSlot {
    /// Seconds since the last search.
    pub(super) timer: f32,
    /// Start of the timer after the first search (spreads searches over frames).
    pub(super) stagger: f32,
    /// Frames the pending request has been deferred.
    pub(super) waited: u32,
    /// The goal changed: search soon.
    pub(super) repath: bool,
    /// How many filter conditions are dropped after empty results (`matching::relax`).
    pub(super) relax: u8,
    /// Searches this frame.
    pub(super) wants: bool,
    /// Its request must be served first.
    pub(super) forced: bool,
    /// Sum of the chosen frames' trajectory errors (metres).
    pub(super) trajectory_error: f64,
    /// Searches that chose a frame.
    pub(super) searches: u32,
    /// Transitions made.
    pub(super) transitions: u32,
    /// Seconds since the last transition (or spawn).
    pub(super) dwell: f32,
    /// The cost of continuing the playing frame, when continuing is allowed, else +∞ (set
    /// with the query).
    pub(super) continue_cost: f32,
    /// Whether it bounds the search (its `max_cost`; else +∞).
    pub(super) bounded: bool,
}

/// One foot: its footsteps, prediction and output.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Foot {
    /// Where it last landed (world).
    pub(super) prev: Footstep,
    /// Where it will land: predicted in the air, locked once landed.
    pub(super) next: Footstep,
    /// The database stride it is in.
    pub(super) stride: u32,
    /// It rested on `prev` last frame.
    pub(super) was_planted_prev: bool,
    /// It has landed on `next` in this stride.
    pub(super) landed: bool,
    /// It lifted off in this stride (so a prediction at lift-off exists).
    pub(super) lifted: bool,
    /// `next` at lift-off (NaN for a swing the foot was placed in: nothing predicted it).
    pub(super) predicted_at_liftoff: Vec3,
    /// Damped ground height under `next`.
    pub(super) height: Spring<f32>,
    /// Damped ground normal under `next`.
    pub(super) normal: Spring<Vec3>,
    /// Damped ground normal under the foot's target (the foot tilts to it).
    pub(super) tilt: Spring<Vec3>,
    /// Decaying offset after a re-base.
    pub(super) blend: Inertializer,
    /// Placed since the last spawn or teleport.
    pub(super) initialised: bool,
    /// What the frame hands out.
    pub(super) out: FootOutput,
    /// How far the posed footbase moved in the last frame (where a swinging foot's sole
    /// points are about to go: the look-ahead for ground in their way).
    pub(super) step: Vec3,
    /// How far the footbase target moved in the last frame (where the target would go on
    /// without a transition; a corrective step's starting speed).
    pub(super) target_step: Vec3,
    /// A transition happened since lift-off.
    pub(super) interrupted: bool,
    /// A landing this frame.
    pub(super) event: Option<Landing>,
    /// How far the ankle fell short of its goal last frame (IK): from the goal to where
    /// the ankle got (world, metres; zero in the baseline mode).
    pub(super) short: Vec3,
    /// A corrective step under way.
    pub(super) correction: Option<Correction>,
    /// The clip's stride changed this frame with the foot in the air.
    pub(super) restrided: bool,
    /// Decaying offset of the ankle relative to its footbase (character space) after a
    /// transition: the foot keeps its pose on the footstep and eases into the new clip's.
    pub(super) ankle_blend: Spring<Vec3>,
    /// The ankle relative to its footbase used last frame (character space).
    pub(super) last_ankle_offset: Vec3,
    /// Decaying offset of the foot's yaw relative to its footbase after a transition.
    pub(super) yaw_blend: Spring<f32>,
    /// The foot's yaw relative to the animated footbase used last frame.
    pub(super) last_yaw_turn: f32,
    /// The last frame's step of `last_yaw_turn`, radians.
    pub(super) yaw_turn_step: f32,
    /// The sole point a planted foot stands on, held still in the world.
    pub(super) lock: Option<SoleLock>,
    /// How far the lock moves the foot horizontally (world); decays once the foot lifts.
    pub(super) lock_shift: Spring<Vec3>,
    /// The last frame's step of `last_ankle_offset` (character space).
    pub(super) ankle_step: Vec3,
    /// The side the knee last clearly bent to (character space, unit; zero before the
    /// first clear bend).
    pub(super) knee_side: Vec3,
    /// The angle from `knee_side` to the animated knee's side last frame (the way round
    /// it was taken).
    pub(super) knee_turn: f32,
    /// How far a swinging foot is lifted to clear ground it is about to meet (a step's
    /// edge, a bump), metres, eased toward what its sole points will need.
    pub(super) clearance: Spring<f32>,
    /// Seconds of swing that were left when [`Self::blend`] last started (0: it decays by
    /// its half-life alone).
    pub(super) blend_window: f32,
    /// The half-life the swing's transition offset decays by (0: `Settings::blend_halflife`).
    pub(super) blend_halflife: f32,
    /// Seconds since [`Self::blend`] last started.
    pub(super) blend_elapsed: f32,
    /// The share of [`Self::blend`] applied this frame: it runs out with the swing.
    pub(super) blend_scale: f32,
    /// Seconds since the foot was last planted.
    pub(super) air_time: f32,
    /// How firmly a swinging foot is eased onto the ground before it lands (1 on it, 0
    /// free), as used last frame.
    pub(super) landing_ease: f32,
}

/// A foot landed: where, the prediction at lift-off, whether a transition interrupted its
/// swing, whether it was a corrective step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Landing {
    pub(super) at: Vec3,
    pub(super) predicted: Option<Vec3>,
    pub(super) interrupted: bool,
    pub(super) corrective: bool,
}

/// A corrective step: a planted foot the leg cannot reach steps from `from` to where the
/// clip puts it, over [`CORRECTION_TIME`] seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Correction {
    pub(super) from: Footstep,
    /// Where it steps: `None`, where the clip puts the foot (a stretched leg's step);
    /// a footstep, there (a foot set down at arrival, under where it was).
    pub(super) to: Option<Footstep>,
    pub(super) elapsed: f32,
    /// Where it was stepping last frame (on the ground).
    pub(super) aim: Footstep,
    /// After a transition during the step: how far the new clip's foot is from where the
    /// step was going (horizontal position, yaw), faded out over the rest of the step...
    pub(super) shift: Footstep,
    /// ... from this fraction of it on.
    pub(super) shift_from: f32,
    /// The foot's horizontal velocity as the step started (world, m/s).
    pub(super) velocity: Vec3,
}

/// How long a corrective step takes, seconds.
pub(super) const CORRECTION_TIME: f32 = 0.25;

/// A planted foot's contact: which sole point (0 heel, 1 toe) and where it stays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SoleLock {
    pub(super) point: usize,
    pub(super) at: Vec3,
}

/// Per-character pose buffers (allocated at spawn, one slot per joint of the largest
/// skeleton).
#[derive(Debug, Clone, Default)]
pub(super) struct PoseBuffers {
    /// The pose played: local rotations with the transition offsets applied (the root
    /// joint's in character space), before IK.
    pub(super) rot: Vec<Quat>,
    /// The clip's frame: local rotations (blended between its two neighbouring frames).
    pub(super) clip_rot: Vec<Quat>,
    /// The clip's local translations.
    pub(super) clip_pos: Vec<Vec3>,
    /// Scratch rotations.
    pub(super) scratch_rot: Vec<Quat>,
    /// Scratch translations.
    pub(super) scratch_pos: Vec<Vec3>,
    /// Inertialization offsets of the local rotations (scaled axis-angle, decaying).
    pub(super) rot_offsets: Vec<Spring<Vec3>>,
    /// Inertialization offsets of the local translations (decaying).
    pub(super) pos_offsets: Vec<Spring<Vec3>>,
    /// Whether any offset is still decaying.
    pub(super) blending: bool,
    /// The last frame's `rot`, `global_rot` and `cs` (swapped in each frame): with the
    /// frame before, where the pose would be now had the clip not changed.
    pub(super) prev_rot: Vec<Quat>,
    /// The last frame's `global_rot`.
    pub(super) prev_global_rot: Vec<Quat>,
    /// The last frame's `cs`.
    pub(super) prev_cs: Vec<Vec3>,
    /// Frames posed since the pose was last reset (up to 2: both buffers valid).
    pub(super) history: u8,
    /// Character-space rotations (FK of `rot`).
    pub(super) global_rot: Vec<Quat>,
    /// Character-space joint positions (FK).
    pub(super) cs: Vec<Vec3>,
    /// Character-space positions of the frame without the offsets (legs only, while
    /// blending): where the clip's footbases belong.
    pub(super) cs_clip: Vec<Vec3>,
    /// World rotations after IK.
    pub(super) world_rot: Vec<Quat>,
    /// World joint positions after IK.
    pub(super) world: Vec<Vec3>,
    /// Joints of the skeleton drawn now (0 when joints are not computed).
    pub(super) joints: usize,
    /// The skeleton (index into the schema) posed last frame.
    pub(super) skeleton: Option<usize>,
    /// Per joint, at a transition between two skeletons of one family: the rotation from
    /// the new skeleton's joint frame to the old one's (scratch).
    pub(super) align: Vec<Quat>,
    /// At a transition, the new clip one frame earlier: local rotations (scratch), so the
    /// offsets start with the velocity the old pose had.
    pub(super) before_rot: Vec<Quat>,
    /// Its local translations (scratch).
    pub(super) before_pos: Vec<Vec3>,
    /// Its character-space rotations (scratch).
    pub(super) before_global_rot: Vec<Quat>,
    /// Its character-space positions (scratch).
    pub(super) before_cs: Vec<Vec3>,
    /// The clip time the `before_*` pose is of, when it was decoded this frame.
    pub(super) before_time: Option<f32>,
}

impl PoseBuffers {
    /// Buffers for skeletons of up to `joints` joints.
    pub(super) fn new(joints: usize) -> PoseBuffers {
        PoseBuffers {
            rot: vec![Quat::IDENTITY; joints],
            clip_rot: vec![Quat::IDENTITY; joints],
            clip_pos: vec![Vec3::ZERO; joints],
            scratch_rot: vec![Quat::IDENTITY; joints],
            scratch_pos: vec![Vec3::ZERO; joints],
            rot_offsets: vec![Spring::default(); joints],
            pos_offsets: vec![Spring::default(); joints],
            blending: false,
            prev_rot: vec![Quat::IDENTITY; joints],
            prev_global_rot: vec![Quat::IDENTITY; joints],
            prev_cs: vec![Vec3::ZERO; joints],
            history: 0,
            global_rot: vec![Quat::IDENTITY; joints],
            cs: vec![Vec3::ZERO; joints],
            cs_clip: vec![Vec3::ZERO; joints],
            world_rot: vec![Quat::IDENTITY; joints],
            world: vec![Vec3::ZERO; joints],
            joints: 0,
            skeleton: None,
            align: vec![Quat::IDENTITY; joints],
            before_rot: vec![Quat::IDENTITY; joints],
            before_pos: vec![Vec3::ZERO; joints],
            before_global_rot: vec![Quat::IDENTITY; joints],
            before_cs: vec![Vec3::ZERO; joints],
            before_time: None,
        }
    }

    /// Forgets every transition offset (after a teleport).
    pub(super) fn clear_offsets(&mut self) {
        self.rot_offsets.fill(Spring::default());
        self.pos_offsets.fill(Spring::default());
        self.blending = false;
        self.history = 0;
    }
}
