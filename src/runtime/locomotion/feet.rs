//! The feet phases: each foot's state (its footsteps and stride, re-based on a clip
//! change), footstep prediction, and stride retargeting (the footbase the IK aims at).

use glam::{Quat, Vec3};

use super::data::{ClipSpan, LocomotionData, NextCycle, RootSample, SkeletonRig};
use super::motion::facing_yaw;
use super::pose::clip_position;
use super::state::{Body, CORRECTION_TIME, Correction, Foot, Landing, Playback, PoseBuffers};
use super::{Goal, Settings};
use crate::anim::rotation::{wrap_angle, yaw_quat};
use crate::anim::stride::{Footstep, TrajectorySample, flags as sflags, rebuild_footbase};
use crate::db::format::frame_flags;
use crate::runtime::ground::Ground;
use crate::runtime::spring::{Inertializer, Spring};

/// The trajectory samples of `leg` at the two frames around a fractional time.
#[derive(Clone, Copy, Default)]
pub(super) struct Samples {
    pub(super) stride: usize,
    pub(super) sample: TrajectorySample,
    pub(super) stride1: usize,
    pub(super) sample1: TrajectorySample,
    pub(super) u: f32,
    /// Across a looping clip's seam: where its next cycle puts the second frame's clip-space
    /// footsteps, and whether its stride is the first's one cycle on.
    pub(super) seam: Option<(NextCycle, bool)>,
}

impl Samples {
    /// Whether both frames are in one stride (a stride across a looping clip's seam is one
    /// stride, stored once per cycle).
    pub(super) fn one_stride(&self) -> bool {
        self.stride1 == self.stride || self.seam.is_some_and(|(_, twins)| twins)
    }
}

pub(super) fn read_sample(lib: &LocomotionData, leg: usize, g: usize) -> (usize, TrajectorySample) {
    let db = &*lib.db;
    use crate::db::format::TrajectoryColumn as C;
    let col = |c: C| db.trajectory_column(c, leg)[g];
    (
        db.trajectory_strides(leg)[g] as usize,
        TrajectorySample {
            progression: col(C::Progression),
            offset: Vec3::new(col(C::OffsetX), col(C::OffsetY), col(C::OffsetZ)),
            rotation_offset: col(C::Rotation),
            flags: db.trajectory_flags(leg)[g] as u8,
        },
    )
}

pub(super) fn sample_at(lib: &LocomotionData, span: &ClipSpan, leg: usize, t: f32) -> Samples {
    let (g0, g1, u) = span.frames_at(t);
    let (stride, sample) = read_sample(lib, leg, g0);
    let (stride1, sample1) = read_sample(lib, leg, g1);
    Samples {
        stride,
        sample,
        stride1,
        sample1,
        u,
        seam: (g1 < g0).then(|| (lib.next_cycle(span), lib.seam_twins(span, stride, stride1))),
    }
}

/// The clip's own footbase (clip space) at the samples' time: each neighbouring frame's
/// rebuilt from its stride's footsteps, blended.
pub(super) fn clip_footbase(lib: &LocomotionData, samples: &Samples) -> Footstep {
    let (rec, rec1) = (lib.stride(samples.stride), lib.stride(samples.stride1));
    let mut fb1 = rebuild_footbase(&footstep(rec1.prev), &footstep(rec1.next), &samples.sample1);
    if let Some((next, _)) = samples.seam {
        fb1 = next.apply(fb1);
    }
    lerp_footstep(
        rebuild_footbase(&footstep(rec.prev), &footstep(rec.next), &samples.sample),
        fb1,
        samples.u,
    )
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

/// What every phase of one character's frame reads.
pub(super) struct FrameCtx<'a> {
    pub(super) lib: &'a LocomotionData,
    pub(super) settings: &'a Settings,
    pub(super) dt: f32,
    pub(super) ground: &'a dyn Ground,
    pub(super) goal: &'a Goal,
    pub(super) pb: &'a Playback,
    pub(super) span: ClipSpan,
    pub(super) rig: &'a SkeletonRig,
    /// The clip's root at the playing time (clip space).
    pub(super) root: RootSample,
    /// The character's facing.
    pub(super) yaw: f32,
    /// The same as a rotation.
    pub(super) facing: Quat,
    /// A transition started this frame.
    pub(super) transitioned: bool,
    /// One frame's decay of transition offsets.
    pub(super) decay: crate::runtime::spring::Decay,
}

impl FrameCtx<'_> {
    /// To the world from character space (`drop`: how far the pelvis is lowered).
    #[inline]
    pub(super) fn to_world(&self, body: &Body, drop: f32, p: Vec3) -> Vec3 {
        body.position + Vec3::new(0.0, -drop, 0.0) + self.facing * p
    }

    /// The ground height under `p` (cast from above it), if there is ground.
    #[inline]
    pub(super) fn ground_under(&self, p: Vec3) -> Option<f32> {
        self.ground.height_under(p.x, p.z, p.y)
    }
}

/// One leg as the clip has it this frame.
#[derive(Clone, Copy, Default)]
pub(super) struct LegFrame {
    /// The trajectory samples around the playing time.
    pub(super) samples: Samples,
    /// The clip's footbase as the character plays it (world, before retargeting).
    pub(super) anim: Footstep,
    /// The animated ankle relative to `anim` (world).
    pub(super) ankle_offset: Vec3,
    /// The foot rests on its previous footstep.
    pub(super) planted_prev: bool,
    /// The foot rests on its next footstep.
    pub(super) planted_next: bool,
    /// The clip has the foot in the air but the character has arrived: it is set down on
    /// a footstep (with a short step from where it is, not in a jump).
    pub(super) set_down: bool,
}

impl LegFrame {
    /// The foot rests on a footstep.
    pub(super) fn planted(&self) -> bool {
        self.planted_prev || self.planted_next
    }
}

/// Reads leg `leg` of the clip at the playing time: its samples and its footbase where the
/// character plays it, moved with the pose's transition offsets.
pub(super) fn read_leg(ctx: &FrameCtx, body: &Body, pose: &PoseBuffers, leg: usize) -> LegFrame {
    let mut samples = sample_at(ctx.lib, &ctx.span, leg, ctx.pb.time);
    let fb_clip = clip_footbase(ctx.lib, &samples);
    let on = sflags::PLANTED_PREV | sflags::PLANTED_NEXT;
    let set_down = body.arrived && samples.sample.flags & on == 0;
    if body.arrived {
        // Standing at the goal on a held frame: a foot the frame has in the air rests on
        // the footstep it left, or, in the last third of its swing, on the one it was
        // landing on (arrival waits for a landing or every foot planted, so the other feet
        // have just left theirs).
        let late = in_late_swing(ctx, leg);
        for s in [&mut samples.sample, &mut samples.sample1] {
            if s.flags & on == 0 {
                s.flags |= if late {
                    sflags::PLANTED_NEXT
                } else {
                    sflags::PLANTED_PREV
                };
            }
        }
    }
    let ankle = ctx.rig.chains[leg][2];
    let inv = yaw_quat(-ctx.root.yaw);
    // The footbase moves with the ankle's transition offset.
    let fb_cs =
        inv * (fb_clip.position - ctx.root.position) + pose.cs[ankle] - clip_position(pose, ankle);
    let anim = Footstep {
        position: ctx.to_world(body, 0.0, fb_cs),
        yaw: ctx.yaw + fb_clip.yaw - ctx.root.yaw,
    };
    let flags = samples.sample.flags;
    LegFrame {
        samples,
        anim,
        ankle_offset: ctx.facing * (pose.cs[ankle] - fb_cs),
        planted_prev: flags & sflags::PLANTED_PREV != 0,
        planted_next: flags & sflags::PLANTED_NEXT != 0,
        set_down,
    }
}

/// How far a foot point moved in a frame, from `from` to `to`: zero for a jump of a metre
/// or more (a teleport or a first frame) or a non-finite one.
pub(super) fn frame_step(from: Vec3, to: Vec3) -> Vec3 {
    let step = to - from;
    if step.is_finite() && step.length_squared() < 1.0 {
        step
    } else {
        Vec3::ZERO
    }
}

/// Foot state: places a new foot, re-bases the footsteps on a clip change (the foot stays
/// where it is in the world) and moves on to the next stride, with landing events.
pub(super) fn foot_state(ctx: &FrameCtx, body: &Body, leg: &LegFrame, foot: &mut Foot) {
    let stride = leg.samples.stride as u32;
    let planted = leg.planted();
    if !foot.initialised {
        // Start from the clip's feet, put on the ground: a planted foot on its footstep, a
        // foot in the air between its stride's own footsteps (where the clip has them
        // around the character), so its swing goes on as the clip plays it.
        let on_ground = |mut fs: Footstep| {
            if let Some(g) = ctx.ground_under(fs.position) {
                fs.position.y = g;
            }
            fs
        };
        let mut fb = leg.anim;
        let p = fb.position;
        if let Some(h) = ctx.ground.ground_under(p.x, p.z, p.y) {
            fb.position.y = h.height;
            foot.normal.value = h.normal;
        } else {
            foot.normal.value = Vec3::Y;
        }
        let rec = ctx.lib.stride(leg.samples.stride);
        let around = |fs: [zerocopy::little_endian::F32; 4]| {
            let fs = footstep(fs);
            let cs = yaw_quat(-ctx.root.yaw) * (fs.position - ctx.root.position);
            on_ground(Footstep {
                position: ctx.to_world(body, 0.0, cs),
                yaw: ctx.yaw + fs.yaw - ctx.root.yaw,
            })
        };
        let (prev, next) = if leg.planted_prev {
            (fb, around(rec.next))
        } else if leg.planted_next {
            (around(rec.prev), fb)
        } else {
            (around(rec.prev), around(rec.next))
        };
        // A foot in the air has been since the clip lifted it.
        let now = ctx.span.first as f32 + ctx.pb.time;
        let air = (now - rec.events[1].get()) / ctx.span.fps;
        foot.air_time = if planted || !air.is_finite() {
            0.0
        } else {
            air.max(0.0)
        };
        let usable = |fs: &Footstep| fs.position.is_finite() && fs.yaw.is_finite();
        foot.prev = if usable(&prev) { prev } else { fb };
        foot.next = if usable(&next) { next } else { fb };
        foot.stride = stride;
        foot.height = Spring {
            value: fb.position.y,
            velocity: 0.0,
        };
        foot.was_planted_prev = leg.planted_prev;
        foot.landed = leg.planted_next;
        // A foot placed in the air is lifted: its landing moves at a bounded speed from
        // here on, as any swing's does, never in a jump. (No lift-off predicted it: its
        // landing reports no prediction.)
        foot.lifted = !planted;
        foot.interrupted = false;
        foot.predicted_at_liftoff = Vec3::NAN;
        foot.blend = Inertializer::default();
        foot.blend_window = 0.0;
        foot.blend_scale = 1.0;
        foot.blend_halflife = 0.0;
        foot.initialised = true;
        foot.out.footbase = fb;
        foot.out.target = fb;
        foot.step = Vec3::ZERO;
        foot.target_step = Vec3::ZERO;
        foot.ankle_blend = Spring::default();
        foot.last_ankle_offset = ctx.facing.inverse() * leg.ankle_offset;
        foot.ankle_step = Vec3::ZERO;
        foot.yaw_blend = Spring::default();
        foot.last_yaw_turn = wrap_angle(fb.yaw - leg.anim.yaw);
        foot.yaw_turn_step = 0.0;
        foot.lock = None;
        foot.lock_shift = Spring::default();
        foot.short = Vec3::ZERO;
        foot.correction = None;
    } else if ctx.transitioned {
        // Re-base on the new clip: the foot stays where it is in the world (its target and
        // its sole lock's shift; not what the leg fell short by, which the IK would fall
        // short by again).
        let here = Footstep {
            position: foot.out.target.position + foot.lock_shift.value,
            yaw: foot.out.target.yaw,
        };
        if planted {
            // The new clip has this foot planted: it rests where it is, on the ground (its
            // height above the ground blends out).
            let p = here.position;
            let g = ctx.ground_under(p).unwrap_or(p.y);
            let rest = Footstep {
                position: Vec3::new(p.x, g, p.z),
                yaw: here.yaw,
            };
            if foot.lifted && !foot.landed {
                // It lands as the clip changes, where it is now: at the end of its swing (on
                // its way down, within a few centimetres of the landing predicted), or cut
                // short, when its swing predicted nothing (no prediction is reported).
                let d = rest.position - foot.next.position;
                let arriving = Vec3::new(d.x, 0.0, d.z).length() < ARRIVING && p.y - g < ARRIVING;
                foot.event = Some(Landing {
                    at: rest.position,
                    predicted: arriving
                        .then_some(foot.predicted_at_liftoff)
                        .filter(|p| p.is_finite()),
                    interrupted: true,
                    corrective: false,
                });
            }
            // The swing (if any) is over: it rests on a footstep now.
            foot.lifted = false;
            if leg.planted_prev {
                foot.prev = rest;
                foot.landed = false;
            } else {
                foot.next = rest;
                foot.landed = true;
            }
            foot.blend.offset = Vec3::new(0.0, p.y - g, 0.0);
            foot.blend.velocity = Vec3::ZERO;
            // Where it is includes the shift that held its sole point still: that is in
            // the footstep now (kept as well, a new sole lock would shift the foot again).
            foot.lock_shift = Spring::default();
        }
        foot.stride = stride;
        foot.interrupted |= foot.lifted && !leg.planted_prev;
        foot.was_planted_prev = leg.planted_prev;
    } else if stride != foot.stride
        && ctx
            .lib
            .seam_twins(&ctx.span, foot.stride as usize, stride as usize)
    {
        // Across a looping clip's seam into the same stride one cycle on: its footsteps
        // stay.
        foot.stride = stride;
    } else if stride != foot.stride {
        // A new stride: the footstep it lands on is its new previous footstep. (A clip
        // whose stride changes while the foot is in the air makes the swing jump: the
        // retargeting blends it out.)
        foot.restrided = !planted;
        if !foot.landed {
            foot.event = Some(Landing {
                at: foot.next.position,
                predicted: foot
                    .lifted
                    .then_some(foot.predicted_at_liftoff)
                    .filter(|p| p.is_finite()),
                interrupted: foot.interrupted,
                corrective: false,
            });
        }
        foot.prev = foot.next;
        foot.stride = stride;
        foot.landed = false;
        foot.lifted = false;
    }
}

/// The fastest a swinging foot's predicted landing turns, radians per second (about a
/// turn in a second: path curves pass, a corner's jump in the path's heading does not).
const MAX_LANDING_TURN_SPEED: f32 = 6.0;

/// A swinging foot put down by a transition this close to its predicted landing (and the
/// ground) was landing anyway, metres.
const ARRIVING: f32 = 0.05;

/// A planted foot whose ankle falls this far short of its goal makes a corrective step,
/// metres.
const RELEASE_SHORTFALL: f32 = 0.01;

/// A foot set down at arrival further than this from its footstep steps down (where it
/// is, with a corrective step), metres.
const SET_DOWN_GAP: f32 = 0.005;

/// The height of a corrective step's arc, in leg lengths.
const CORRECTION_CLEARANCE: f32 = 0.06;

/// Footstep prediction: where the foot of a swing (or a stance about to end) lands — the
/// remaining root-motion distance to the stride's end, scaled, along the path, the
/// stride's end offset, and the ground under it; then lift-off and landing.
pub(super) fn predict(ctx: &FrameCtx, body: &Body, index: usize, leg: &LegFrame, foot: &mut Foot) {
    let (settings, dt) = (ctx.settings, ctx.dt);
    let rec = ctx.lib.stride(leg.samples.stride);
    if !leg.planted_next || !foot.landed {
        let to_stance = ctx
            .lib
            .distance_to(&ctx.span, ctx.pb.time, rec.end.get() as i64);
        let goal = ctx.goal;
        let s_land = (body.s + body.scale_now * to_stance).min(goal.path.length());
        let at = goal.path.position(s_land) + body.offset.offset;
        let yaw = facing_yaw(goal, s_land, at, ctx.yaw);
        let end = footstep(rec.end_offset);
        let p = at + yaw_quat(yaw) * end.position;
        let mut next = Footstep {
            position: p,
            yaw: yaw + end.yaw,
        };
        if next.position.is_finite() && next.yaw.is_finite() {
            fit_to_tread(ctx, index, foot.height.value, &mut next);
            if foot.lifted && !leg.planted_prev {
                // In the air the goal moves at a bounded speed: a path change moves the
                // landing gradually, never in a jump; after a transition the foot keeps
                // the landing it was aimed at (the new clip's swing is retargeted to it).
                let speed = if foot.interrupted {
                    settings.prediction_follow_speed_after_transition
                } else {
                    settings.prediction_follow_speed
                };
                // A landing kept through a transition that the leg falls short of in the
                // last third of the swing comes toward the body by the shortfall, at a
                // bounded speed (no further: it stays as near its prediction as the leg
                // allows).
                let unreached = foot.interrupted
                    && in_late_swing(ctx, index)
                    && foot.short.length() > SWING_SHORTFALL;
                let (d, step) = if unreached {
                    (foot.short, settings.unreached_landing_follow_speed * dt)
                } else {
                    (next.position - foot.next.position, speed * dt)
                };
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
                // Its yaw turns at a bounded rate too: a landing that moves past a corner
                // of the path would otherwise turn the foot by the whole corner at once.
                let turn = wrap_angle(next.yaw - foot.next.yaw);
                let most = MAX_LANDING_TURN_SPEED * dt;
                if foot.next.yaw.is_finite() {
                    next.yaw = foot.next.yaw + turn.clamp(-most, most);
                }
            }
            // The ground under the landing it will really make (not under the raw
            // prediction, which may be far ahead of it on a slope).
            let q = next.position;
            if let Some(h) = ctx
                .ground
                .ground_under(q.x, q.z, foot.height.value.max(q.y))
            {
                if foot.lifted || leg.planted_prev {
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
            foot.next = next;
        }
    }
    if foot.was_planted_prev && !leg.planted_prev {
        foot.lifted = true;
        foot.interrupted = false;
        foot.predicted_at_liftoff = foot.next.position;
    }
    foot.was_planted_prev = leg.planted_prev;
    if leg.planted_next && !foot.landed {
        foot.landed = true;
        // The foot lands on the ground under it, wherever the damped height had got to.
        if let Some(g) = ctx.ground_under(foot.next.position) {
            foot.next.position.y = g;
        }
        foot.event = Some(Landing {
            at: foot.next.position,
            predicted: foot
                .lifted
                .then_some(foot.predicted_at_liftoff)
                .filter(|p| p.is_finite()),
            interrupted: foot.interrupted,
            corrective: false,
        });
    }
}

/// The largest acceleration a swinging foot's transition offset starts with, m/s² (a pop
/// is 108 m/s², 3 cm in a frame's second difference at 60 Hz).
const MAX_SWING_BLEND_ACCELERATION: f32 = 40.0;

/// The longest half-life a swinging foot's transition offset is given, seconds.
const MAX_SWING_BLEND_HALFLIFE: f32 = 0.25;

/// The half-life for a swinging foot's transition offset: `halflife`, lengthened (up to
/// [`MAX_SWING_BLEND_HALFLIFE`]) so the offset starts with an acceleration within
/// [`MAX_SWING_BLEND_ACCELERATION`] (a critically damped offset `x` moving at `v` starts at
/// `λ² x + 2 λ v`, `λ = 2 ln 2 / half-life`): a foot swinging on at 5 m/s against the new
/// clip's swing had turned round within three frames.
fn swing_blend_halflife(halflife: f32, blend: &Inertializer) -> f32 {
    let (x, v) = (blend.offset.length(), blend.velocity.length());
    let a = MAX_SWING_BLEND_ACCELERATION;
    let lambda = if x > 1e-6 {
        (-v + (v * v + x * a).sqrt()) / x
    } else if v > 1e-6 {
        a / (2.0 * v)
    } else {
        return halflife;
    };
    let needed = 2.0 * std::f32::consts::LN_2 / lambda;
    if needed.is_finite() {
        halflife.max(needed.min(MAX_SWING_BLEND_HALFLIFE))
    } else {
        halflife
    }
}

/// The playing frame has leg `leg` in the last third of its swing.
fn in_late_swing(ctx: &FrameCtx, leg: usize) -> bool {
    leg < 8
        && ctx.lib.db.frame_flags()[ctx.pb.frame as usize]
            & (1 << (frame_flags::LATE_SWING_SHIFT + leg as u32))
            != 0
}

/// A swinging foot whose ankle falls this far short of its goal is out of reach, metres.
const SWING_SHORTFALL: f32 = 0.02;

/// A height change under a foot beyond what an even slope gives is a step's edge, metres.
const TREAD_EDGE: f32 = 0.02;

/// How far from a step's edge a landing moved off it is put, in foot lengths.
const TREAD_MARGIN: f32 = 0.2;

/// How far a landing moved back from a riser up keeps its toe from it, in foot lengths: a
/// foot that lifts off with its toe at a riser scrapes up it.
const RISER_MARGIN: f32 = 0.5;

/// The farthest a landing is moved to stand on one tread, in foot lengths.
const MAX_TREAD_SHIFT: f32 = 1.0;

/// How much nearer, in foot lengths, the tread a landing is already on counts (so a
/// landing moving with the body does not swap treads back and forth).
const TREAD_STAY: f32 = 0.15;

/// Moves a landing whose foot would straddle a step's edge (heel on one tread, toe on
/// another) along the foot until the whole foot is on one tread, the nearer way (the tread
/// at `height`, where the landing was, counted [`TREAD_STAY`] nearer), at most
/// [`MAX_TREAD_SHIFT`]. A foot on even ground or a slope, and a paw, are left where they
/// are.
fn fit_to_tread(ctx: &FrameCtx, leg: usize, height: f32, next: &mut Footstep) {
    let length = ctx.rig.foot_lengths[leg];
    if length < 0.05 || !height.is_finite() {
        return;
    }
    let dir = Vec3::new(next.yaw.sin(), 0.0, next.yaw.cos());
    let from = next.position.y.max(height);
    let at = |t: f32| {
        let p = next.position + dir * (t * length);
        ctx.ground.height_under(p.x, p.z, from)
    };
    let (Some(heel), Some(toe)) = (at(0.0), at(1.0)) else {
        return;
    };
    let rise = toe - heel;
    // (The middle is cast only where heel and toe differ: on even ground two casts do.)
    if rise.abs() < TREAD_EDGE {
        return;
    }
    match at(0.5) {
        Some(mid) if (mid - 0.5 * (heel + toe)).abs() >= 0.25 * rise.abs() => {}
        _ => return,
    }
    // The edge, between the last point at the heel's height and the first at the toe's.
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..5 {
        let t = 0.5 * (lo + hi);
        match at(t) {
            Some(h) if (h - heel).abs() < (h - toe).abs() => lo = t,
            Some(_) => hi = t,
            None => return,
        }
    }
    let edge = 0.5 * (lo + hi);
    let back = -(1.0 - edge
        + if rise > 0.0 {
            RISER_MARGIN
        } else {
            TREAD_MARGIN
        });
    let forward = edge + TREAD_MARGIN;
    let stay = |shift: f32, tread: f32| {
        shift.abs()
            - if (height - tread).abs() < TREAD_EDGE {
                TREAD_STAY
            } else {
                0.0
            }
    };
    let shift = if stay(back, heel) <= stay(forward, toe) {
        back
    } else {
        forward
    };
    if shift.abs() <= MAX_TREAD_SHIFT {
        next.position += dir * (shift * length);
    }
}

/// The shortest time a swing's transition offset is given to run out, seconds.
const MIN_BLEND_WINDOW: f32 = 0.1;

/// Seconds until the strike that ends the stride `rec` (negative once past it).
fn swing_left(ctx: &FrameCtx, rec: &crate::db::format::StrideRecord) -> f32 {
    let now = ctx.span.first as f32 + ctx.pb.time;
    (rec.events[2].get() - now) / ctx.span.fps
}

/// A clip's foot turns and shifts on the ground before it lifts off and after it strikes
/// (a heel or toe pivot; a footstep is where the foot rests on average), which a foot
/// planted exactly on its footstep does not: a swing rebuilt from the clip's stride would
/// start and end that far off its footsteps, a jump. The gaps are those of the clip's
/// planted frames next to the swing (its last frame on the footstep it leaves and its first
/// on the one it lands on) rebuilt between the foot's footsteps; faded across the swing,
/// they make the foot leave its footstep and reach the next one as the clip's does.
struct SwingAnchors {
    /// The planted frames either side of the swing (global).
    off: f32,
    strike: f32,
    /// The footsteps less the rebuilt frames there (horizontal position, yaw).
    lift: Footstep,
    land: Footstep,
}

impl SwingAnchors {
    /// The correction at global frame `g` of the swing.
    fn at(&self, g: f32) -> Footstep {
        let x = ((g - self.off) / (self.strike - self.off)).clamp(0.0, 1.0);
        let c = lerp_footstep(self.lift, self.land, x * x * (3.0 - 2.0 * x));
        if c.position.is_finite() && c.yaw.is_finite() {
            c
        } else {
            Footstep::default()
        }
    }
}

/// The anchors of the swing of stride `stride` of leg `leg` (none when a planted frame next
/// to it lies outside the playing clip).
fn swing_anchors(ctx: &FrameCtx, leg: usize, stride: usize, foot: &Foot) -> Option<SwingAnchors> {
    let rec = ctx.lib.stride(stride);
    let [_, off, strike, _] = rec.events.map(|e| e.get());
    let (off, strike) = (off.floor(), strike.ceil());
    let span = &ctx.span;
    let inside = |g: f32| g >= span.first as f32 && g < (span.first + span.frames) as f32;
    if !(strike > off && inside(off) && inside(strike)) {
        return None;
    }
    // (A planted frame may belong to the stride before or after, on the same footstep: its
    // offset from it is taken in this stride's frame.)
    let gap = |g: f32, to: &Footstep, progression: f32| -> Option<Footstep> {
        let (_, mut s) = read_sample(ctx.lib, leg, g as usize);
        if s.flags & (sflags::PLANTED_PREV | sflags::PLANTED_NEXT) == 0 {
            return None;
        }
        s.progression = progression;
        let d = to.position - rebuild_footbase(&foot.prev, &foot.next, &s).position;
        Some(Footstep {
            position: Vec3::new(d.x, 0.0, d.z),
            yaw: -s.rotation_offset,
        })
    };
    Some(SwingAnchors {
        off,
        strike,
        lift: gap(off, &foot.prev, 0.0)?,
        land: gap(strike, &foot.next, 1.0)?,
    })
}

/// Stride retargeting: the footbase between the previous footstep and the next, rebuilt
/// from the clip's trajectory samples (step height scaled with the stride-length ratio);
/// a planted foot is exactly its footstep. Sets the foot's target, planted state and
/// prediction outputs.
pub(super) fn retarget(ctx: &FrameCtx, k: usize, leg: &LegFrame, foot: &mut Foot) {
    let settings = ctx.settings;
    let samples = &leg.samples;
    let rec = ctx.lib.stride(samples.stride);
    let halflife = if foot.blend_halflife > 0.0 {
        foot.blend_halflife
    } else {
        settings.blend_halflife
    };
    foot.blend.update(halflife, ctx.dt);
    let planted = leg.planted();
    if foot.correction.is_some() && !planted {
        // The clip lifts the foot during a corrective step: its swing takes over from
        // where the foot is (on the ground under it), blended like a new stride.
        foot.correction = None;
        let mut from = foot.out.footbase;
        if let Some(g) = ctx.ground_under(from.position) {
            from.position.y = g;
        }
        foot.prev = from;
        foot.restrided = true;
    }
    if planted && foot.blend_window > 0.0 {
        // Landed: what the swing had left of its offset decays by its half-life now.
        foot.blend.offset *= foot.blend_scale;
        foot.blend.velocity *= foot.blend_scale;
        foot.blend.rotation *= foot.blend_scale;
        foot.blend.angular_velocity *= foot.blend_scale;
        foot.blend_window = 0.0;
        foot.blend_scale = 1.0;
        foot.blend_halflife = 0.0;
    }
    let offset = foot.blend.offset;
    let turn = foot.blend.rotation.y;
    if planted && turn != 0.0 {
        // (Its turn too: the footstep turns under the foot.)
        let fs = if leg.planted_prev {
            &mut foot.prev
        } else {
            &mut foot.next
        };
        fs.yaw += turn;
        foot.blend.rotation = Vec3::ZERO;
        foot.blend.angular_velocity = Vec3::ZERO;
    }
    if planted && (offset.x != 0.0 || offset.z != 0.0) {
        // A swing still blending out of a transition lands where the foot is, not where
        // the blend was taking it: the footstep moves under the foot.
        let d = Vec3::new(offset.x, 0.0, offset.z);
        let fs = if leg.planted_prev {
            &mut foot.prev
        } else {
            &mut foot.next
        };
        fs.position += d;
        if let Some(g) = ctx.ground_under(fs.position) {
            fs.position.y = g;
        }
        if let Some(e) = foot.event.as_mut()
            && !leg.planted_prev
        {
            e.at = fs.position;
        }
        foot.blend.offset = Vec3::new(0.0, offset.y, 0.0);
        foot.blend.velocity.x = 0.0;
        foot.blend.velocity.z = 0.0;
    }
    let (g0, g1, _) = ctx.span.frames_at(ctx.pb.time);
    let on = sflags::PLANTED_PREV | sflags::PLANTED_NEXT;
    let anchors = (samples.sample.flags & samples.sample1.flags & on == 0)
        .then(|| swing_anchors(ctx, k, samples.stride, foot))
        .flatten();
    // A frame's footbase (`g`: its global frame, counted on past a looping clip's seam): a
    // planted one is its footstep; a swinging one is rebuilt between the footsteps (step
    // height scaled with the stride-length ratio), anchored to them at the swing's ends,
    // never below the ground.
    let at = |s: &TrajectorySample, g: usize| -> Footstep {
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
        // Up a step the foot rises early in its swing, down one it comes down late, so it
        // passes over the step's edge instead of being pushed up at it.
        let rise = foot.next.position.y - foot.prev.position.y;
        if rise.is_finite() && rise != 0.0 {
            let p = s.progression.clamp(0.0, 1.0);
            let shaped = if rise > 0.0 {
                1.0 - (1.0 - p).powi(3)
            } else {
                p * p * p
            };
            fb.position.y += rise * (shaped - p);
        }
        if let Some(a) = &anchors {
            let c = a.at(g as f32);
            fb.position += c.position;
            fb.yaw += c.yaw;
        }
        if let Some(g) = ctx.ground_under(fb.position) {
            fb.position.y = fb.position.y.max(g);
        }
        fb
    };
    // The footbase at both neighbouring frames, blended: the next frame's sample is in the
    // same stride, or starts the next one on the footstep this one lands on.
    let fb0 = at(&samples.sample, g0);
    let fb1 = if samples.one_stride() {
        at(
            &samples.sample1,
            if g1 < g0 { g1 + ctx.span.frames } else { g1 },
        )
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
    // In the air, between clip frames, a cubic through the frames either side (up to the
    // footsteps it lifts off and lands on): a clip at 30 fps played at 60 Hz turns its
    // foot's velocity at every clip frame otherwise.
    let swinging = |s: &TrajectorySample| s.flags & on == 0;
    let stride = samples.stride;
    // The target's velocity along the clip (per second of clip time).
    let mut clip_velocity = (fb1.position - fb0.position) * ctx.span.fps;
    // (From its last frame on the footstep it lifts off, too.)
    let lifting = leg.planted_prev && samples.stride1 == stride && swinging(&samples.sample1);
    if (!planted || lifting)
        && samples.u > 1e-4
        && g1 == g0 + 1
        && g0 > ctx.span.first
        && g1 + 1 < ctx.span.first + ctx.span.frames
        && (samples.stride1 == stride || samples.sample1.flags & sflags::PLANTED_PREV != 0)
    {
        let (sm, before) = read_sample(ctx.lib, k, g0 - 1);
        let (sp, after) = read_sample(ctx.lib, k, g1 + 1);
        // A frame of the stride before is on the footstep this swing left; one of the
        // stride after, on the footstep it lands on.
        let pm = if sm == stride {
            Some(at(&before, g0 - 1).position)
        } else {
            (before.flags & sflags::PLANTED_NEXT != 0).then_some(foot.prev.position)
        };
        let pp = if sp == stride {
            Some(at(&after, g1 + 1).position)
        } else {
            (after.flags & sflags::PLANTED_PREV != 0).then_some(foot.next.position)
        };
        if let (Some(pm), Some(pp)) = (pm, pp) {
            let (p0, p1) = (fb0.position, fb1.position);
            // Into the footstep it lands on, the foot comes to rest (no slope at the
            // landing frame: the cubic's slope there is half of `pp - p0`).
            let pp = if samples.sample1.flags & on != 0 && swinging(&samples.sample) {
                p0
            } else {
                pp
            };
            let u = samples.u;
            // Catmull-Rom: 0.5 (2 p0 + a u + b u² + c u³), and its slope in u.
            let a = p1 - pm;
            let b = 2.0 * pm - 5.0 * p0 + 4.0 * p1 - pp;
            let c = 3.0 * p0 - pm - 3.0 * p1 + pp;
            let cubic = 0.5 * (2.0 * p0 + a * u + b * (u * u) + c * (u * u * u));
            let slope = 0.5 * (a + 2.0 * b * u + 3.0 * c * (u * u));
            if cubic.is_finite() && slope.is_finite() {
                target.position = cubic;
                clip_velocity = slope * ctx.span.fps;
            }
        }
    }
    if (ctx.transitioned || foot.restrided) && !planted {
        // Swinging through a transition (or into a new stride without landing): blend from
        // where the target would be now (it moves on by its last step, so it never stops
        // for a frame). The target, not the posed foot: a leg short of its target had the
        // shortfall handed to the soft IK again, which bent the knee in a frame.
        foot.restrided = false;
        let here = foot.out.target.position + foot.target_step;
        foot.blend.offset = here - target.position;
        // And turned as it was (the new clip's swing may turn the foot otherwise).
        let turn = wrap_angle(foot.out.target.yaw - target.yaw);
        foot.blend.rotation = Vec3::new(0.0, if turn.is_finite() { turn } else { 0.0 }, 0.0);
        foot.blend.angular_velocity = Vec3::ZERO;
        // Its velocity too: the foot goes on at the speed it had, not the new clip's.
        let velocity = foot.target_step / ctx.dt - clip_velocity;
        foot.blend.velocity = if velocity.is_finite() && ctx.dt > 0.0 {
            velocity
        } else {
            Vec3::ZERO
        };
        let left = swing_left(ctx, rec).max(MIN_BLEND_WINDOW);
        foot.blend_window = left;
        foot.blend_elapsed = -ctx.dt;
        foot.blend_scale = 1.0;
        foot.blend_halflife = swing_blend_halflife(settings.blend_halflife, &foot.blend);
    }
    if planted {
        target.position.y += foot.blend.offset.y;
    } else {
        // The offset also runs out with the swing, so the foot lands on its footstep.
        if foot.blend_window > 0.0 {
            foot.blend_elapsed += ctx.dt;
            let x = (1.0 - foot.blend_elapsed / foot.blend_window).clamp(0.0, 1.0);
            let scale = x * x * (3.0 - 2.0 * x);
            foot.blend_scale = if scale.is_finite() { scale } else { 1.0 };
        }
        target.position += foot.blend.offset * foot.blend_scale;
        target.yaw += foot.blend.rotation.y * foot.blend_scale;
    }
    // Planted when both neighbouring frames rest on the same footstep (then the target is
    // exactly the locked footstep).
    let mut on_footstep = planted && fb0 == fb1;
    // A foot set down at arrival from the air steps down where it is.
    let set_down = leg.set_down
        && !foot.out.planted
        && foot.out.footbase.position.distance(target.position) > SET_DOWN_GAP;
    // A leg that falls short of its planted foot steps to it (only a foot that stood on its
    // footstep last frame as well: one landing this frame may still be above the ground).
    let stretched = foot.out.planted && foot.short.length() > RELEASE_SHORTFALL;
    if foot.correction.is_none() && on_footstep && (set_down || stretched) {
        // The step goes on at the speed the foot had (a foot set down in its swing had
        // stopped dead in a frame, a pop of the whole leg).
        let v = Vec3::new(foot.target_step.x, 0.0, foot.target_step.z) / ctx.dt;
        let velocity = if v.is_finite() { v } else { Vec3::ZERO };
        // (Set down: on the ground under where the foot is, not back to the footstep it
        // left half a stride away; a foot still moving comes down a little ahead, where it
        // comes to rest without turning back.)
        let here = foot.out.footbase.position + velocity * (CORRECTION_TIME / 3.0);
        let to = set_down.then(|| Footstep {
            position: Vec3::new(
                here.x,
                ctx.ground_under(here).unwrap_or(target.position.y),
                here.z,
            ),
            yaw: foot.out.footbase.yaw,
        });
        // The step starts from the target the foot had, not where the leg got it: a leg
        // short of its footstep had the shortfall handed to the soft IK again, which bent
        // the knee in a frame (5 cm).
        foot.correction = Some(Correction {
            from: foot.out.target,
            to,
            elapsed: 0.0,
            aim: foot.out.target,
            shift: Footstep::default(),
            shift_from: 0.0,
            velocity,
        });
    }
    if let Some(c) = foot.correction.as_mut()
        && ctx.transitioned
        && c.to.is_none()
    {
        // The clip changed under a corrective step aimed at its foot: the aim moves from
        // where it was going to the new clip's foot over the rest of the step (it had
        // jumped there, by the difference between the clips' feet, up to a radian).
        let d = c.aim.position - leg.anim.position;
        c.shift = Footstep {
            position: Vec3::new(d.x, 0.0, d.z),
            yaw: wrap_angle(c.aim.yaw - leg.anim.yaw),
        };
        c.shift_from = (c.elapsed / CORRECTION_TIME).clamp(0.0, 1.0);
    }
    if let Some(c) = foot.correction.as_mut() {
        // A corrective step (the foot is planted in the clip): to where the clip puts
        // the foot under the body, on the ground, in an arc.
        c.elapsed += ctx.dt;
        let u = (c.elapsed / CORRECTION_TIME).clamp(0.0, 1.0);
        let mut to = c.to.unwrap_or_else(|| {
            let left = ((1.0 - u) / (1.0 - c.shift_from)).clamp(0.0, 1.0);
            let left = if left.is_finite() { left } else { 0.0 };
            Footstep {
                position: leg.anim.position + c.shift.position * left,
                yaw: leg.anim.yaw + c.shift.yaw * left,
            }
        });
        if let Some(g) = ctx.ground_under(to.position) {
            to.position.y = g;
        }
        // The aim turns at a bounded rate: a transition late in the step had turned the
        // foot by the clips' difference (38° in two frames).
        let turn = wrap_angle(to.yaw - c.aim.yaw);
        let most = MAX_LANDING_TURN_SPEED * ctx.dt;
        if c.elapsed > 1.5 * ctx.dt && turn.abs() > most && c.aim.yaw.is_finite() {
            to.yaw = c.aim.yaw + turn.clamp(-most, most);
        }
        c.aim = to;
        let e = u * u * (3.0 - 2.0 * u);
        let clearance = CORRECTION_CLEARANCE * ctx.rig.leg_lengths[k];
        target = lerp_footstep(c.from, to, e);
        // (Hermite: from the speed the step started with to rest.)
        target.position += c.velocity * (CORRECTION_TIME * u * (1.0 - u) * (1.0 - u));
        // A foot set down from the air is lifted already: its arc is as much lower.
        let lifted = if c.to.is_some() {
            (c.from.position.y - to.position.y).clamp(0.0, clearance)
        } else {
            0.0
        };
        target.position.y += (clearance - lifted) * (std::f32::consts::PI * u).sin();
        on_footstep = false;
        if u >= 1.0 {
            // Landed: the foot rests there for the rest of its stance.
            if leg.planted_prev {
                foot.prev = to;
            } else {
                foot.next = to;
                foot.landed = true;
            }
            foot.event = Some(Landing {
                at: to.position,
                predicted: None,
                interrupted: false,
                corrective: true,
            });
            foot.blend = Inertializer::default();
            foot.correction = None;
            target = to;
            on_footstep = true;
        }
    }
    foot.target_step = frame_step(foot.out.target.position, target.position);
    foot.out.target = target;
    foot.out.planted = on_footstep;
    foot.out.next = foot.next;
    foot.out.next_normal = foot.normal.value.normalize_or(Vec3::Y);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The initial acceleration of a critically damped offset with this half-life.
    fn start_acceleration(halflife: f32, b: &Inertializer) -> f32 {
        let l = crate::runtime::spring::damping(halflife);
        l * l * b.offset.length() + 2.0 * l * b.velocity.length()
    }

    /// A swinging foot's transition offset starts within the acceleration bound, by a
    /// longer half-life where it must (up to the longest), and keeps the set half-life
    /// where that is gentle enough already; the half-life it gets is checked against the
    /// spring's own decay over a simulated frame.
    #[test]
    fn a_swing_blend_starts_gently() {
        let base = 0.08;
        for (x, v) in [
            (0.0, 0.0),
            (0.01, 0.05),
            (0.2, 0.0),
            (0.05, 2.0),
            (0.2, 4.8),
            (0.0, 3.0),
        ] {
            let b = Inertializer {
                offset: Vec3::new(x, 0.0, 0.0),
                velocity: Vec3::new(v, 0.0, 0.0),
                ..Inertializer::default()
            };
            let h = swing_blend_halflife(base, &b);
            assert!(
                (base..=MAX_SWING_BLEND_HALFLIFE).contains(&h),
                "{x} {v}: {h}"
            );
            let a = start_acceleration(h, &b);
            if h < MAX_SWING_BLEND_HALFLIFE {
                assert!(
                    a <= MAX_SWING_BLEND_ACCELERATION * 1.001,
                    "{x} {v}: {a} m/s² at {h} s"
                );
            }
            if start_acceleration(base, &b) <= MAX_SWING_BLEND_ACCELERATION {
                assert_eq!(h, base, "{x} {v}: a gentle offset keeps the half-life");
            }
            // The spring's first frames move the offset by about a dt² / 2.
            let dt = 1.0 / 600.0;
            let mut s = b;
            s.update(h, dt);
            let moved = (s.offset - b.offset - b.velocity * dt).length();
            assert!(
                moved <= 0.5 * a.max(1e-3) * dt * dt * 1.1 + 1e-7,
                "{x} {v}: {moved}"
            );
        }
        // A foot swinging on at 5 m/s against the new clip's swing needs a longer one.
        let fast = Inertializer {
            velocity: Vec3::new(5.0, 0.0, 0.0),
            ..Inertializer::default()
        };
        assert!(swing_blend_halflife(base, &fast) > 0.2);
    }
}
