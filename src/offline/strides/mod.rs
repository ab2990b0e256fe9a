//! Stride analysis: from an imported clip to footbases, plants, strides and the per-frame
//! trajectories that [`crate::anim::stride::rebuild_footbase`] turns back into footbases
//! between any two footsteps.
//!
//! 1. [`footbase`]: each foot's footbase per frame (Johansen's heel/toe balance).
//! 2. [`contacts`]: plants from height and speed with hysteresis and clean-up.
//! 3. Strides between consecutive footsteps of a foot, several per clip; partial strides at
//!    the ends of one-shot clips; looping clips (detected, or forced) wrap around.
//! 4. Every frame of every foot encoded relative to its stride (see [`crate::anim::stride`]).

pub mod contacts;
pub mod footbase;

use glam::Vec3;

use crate::anim::rotation::{wrap_angle, yaw_quat};
use crate::anim::stride::{
    FootTrajectories, Footstep, StrideTable, TrajectorySample, encode_footbase, flags,
};
use crate::anim::{PoseColumns, RootMotion};
use crate::offline::ImportedClip;
pub use contacts::{ContactOptions, Plant, REFERENCE_LEG_LENGTH, detect_plants};
pub use footbase::{FootbaseTrack, footbase_track};

/// Whether a clip loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LoopMode {
    /// Detect it: the clip loops when its last frame is (closed) or would be followed by
    /// (open) its first frame, in character space.
    #[default]
    Auto,
    /// Treat the clip as one-shot.
    Never,
    /// Treat the clip as looping (open: its first frame follows its last).
    Always,
}

/// Settings of stride analysis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalysisOptions {
    /// Plant detection.
    pub contacts: ContactOptions,
    /// Strides shorter than this (human scale, metres; scaled by leg length) are
    /// stationary: in-place steps.
    pub stationary_length: f32,
    /// Looping.
    pub looping: LoopMode,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        AnalysisOptions {
            contacts: ContactOptions::default(),
            stationary_length: 0.08,
            looping: LoopMode::Auto,
        }
    }
}

/// How a looping clip repeats.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopInfo {
    /// Frames per cycle (`frames − 1` when the last frame repeats the first).
    pub period: usize,
    /// Whether the last frame repeats the first.
    pub closed: bool,
    /// Root motion over one cycle: yaw change.
    pub yaw: f32,
    /// Root motion over one cycle: translation of the cycle map `p ↦ R(yaw) p + t`.
    pub translation: Vec3,
}

impl LoopInfo {
    fn apply(&self, cycles: i32, fs: Footstep) -> Footstep {
        let mut out = fs;
        for _ in 0..cycles.unsigned_abs() {
            out = if cycles > 0 {
                Footstep {
                    position: yaw_quat(self.yaw) * out.position + self.translation,
                    yaw: out.yaw + self.yaw,
                }
            } else {
                Footstep {
                    position: yaw_quat(-self.yaw) * (out.position - self.translation),
                    yaw: out.yaw - self.yaw,
                }
            };
        }
        out
    }
}

/// Everything stride analysis finds in a clip.
#[derive(Debug, Clone, Default)]
pub struct ClipAnalysis {
    /// Footbase per leg.
    pub footbase: Vec<FootbaseTrack>,
    /// Plants per leg (clip frames).
    pub plants: Vec<Vec<Plant>>,
    /// All strides of all feet.
    pub strides: StrideTable,
    /// Per-frame samples of every foot.
    pub trajectories: FootTrajectories,
    /// How the clip loops, if it does.
    pub looping: Option<LoopInfo>,
}

impl ClipAnalysis {
    /// The footbase of `foot` at `frame` rebuilt from its stride's own footsteps.
    pub fn rebuild_own(&self, foot: usize, frame: usize) -> Footstep {
        let s = self.trajectories.stride_of(foot, frame);
        crate::anim::stride::rebuild_footbase(
            &self.strides.prev[s],
            &self.strides.next[s],
            self.trajectories.sample(foot, frame),
        )
    }
}

/// The runs of frames `0..frames` in which `on_ground` is false (a foot in the air), as
/// `start..end` ranges in order.
pub(crate) fn runs_in_air(
    frames: usize,
    on_ground: impl Fn(usize) -> bool,
) -> impl Iterator<Item = std::ops::Range<usize>> {
    let mut f = 0;
    std::iter::from_fn(move || {
        while f < frames && on_ground(f) {
            f += 1;
        }
        if f >= frames {
            return None;
        }
        let start = f;
        while f < frames && !on_ground(f) {
            f += 1;
        }
        Some(start..f)
    })
}

/// Hip-to-ankle length of a leg in the clip's rest offsets, metres.
pub fn leg_length(clip: &ImportedClip, leg: usize) -> f32 {
    let l = &clip.rig.legs[leg];
    let j = &clip.clip.skeleton.joints;
    j[l.knee].offset.length() + j[l.ankle].offset.length()
}

/// Detects whether a clip loops (see [`LoopMode::Auto`]).
pub fn detect_loop(model: &PoseColumns, root: &RootMotion) -> Option<LoopInfo> {
    let n = model.frames();
    if n < 8 {
        return None;
    }
    let cs = |j: usize, f: usize| root.to_character(f, model.translation(j, f));
    let joints = model.joints();
    let mean_dist = |a: &dyn Fn(usize) -> Vec3, b: &dyn Fn(usize) -> Vec3| {
        (0..joints).map(|j| (a(j) - b(j)).length()).sum::<f32>() / joints as f32
    };
    let step = (0..n - 1)
        .map(|f| mean_dist(&|j| cs(j, f + 1), &|j| cs(j, f)))
        .sum::<f32>()
        / (n - 1) as f32;
    if step <= 0.0 {
        return None;
    }
    let closed = mean_dist(&|j| cs(j, n - 1), &|j| cs(j, 0));
    let open = mean_dist(&|j| 2.0 * cs(j, n - 1) - cs(j, n - 2), &|j| cs(j, 0));
    if closed < 0.25 * step {
        Some(loop_info(root, n - 1, true))
    } else if open < 0.5 * step {
        Some(loop_info(root, n, false))
    } else {
        None
    }
}

fn loop_info(root: &RootMotion, period: usize, closed: bool) -> LoopInfo {
    let n = root.frames();
    // Root at the first frame of the next cycle.
    let (end_pos, end_yaw) = if closed {
        (root.position[n - 1], root.yaw[n - 1])
    } else {
        let (d, dyaw) = root.delta(n - 1);
        (
            root.position[n - 1] + root.rotation(n - 1) * d,
            root.yaw[n - 1] + dyaw,
        )
    };
    let yaw = end_yaw - root.yaw[0];
    LoopInfo {
        period,
        closed,
        yaw,
        translation: end_pos - yaw_quat(yaw) * root.position[0],
    }
}

/// Analyses one imported clip.
pub fn analyse(clip: &ImportedClip, options: &AnalysisOptions) -> ClipAnalysis {
    let n = clip.clip.frames();
    let fps = clip.clip.fps() as f32;
    let root = &clip.root_motion;
    let looping = match options.looping {
        LoopMode::Never => None,
        LoopMode::Auto => detect_loop(&clip.model, root),
        LoopMode::Always if n >= 2 => Some(loop_info(root, n, false)),
        LoopMode::Always => None,
    };
    let mut tracks: Vec<FootbaseTrack> = clip
        .rig
        .legs
        .iter()
        .map(|l| footbase_track(&clip.model, l, root))
        .collect();
    let feet = tracks.len();

    // The sequence the strides are found on: the clip, or three cycles of a loop.
    let (ext_tracks, ext_root, offset) = match looping {
        None => (tracks.clone(), root_frames(root, 0..n), 0usize),
        Some(lp) => {
            let ext: Vec<FootbaseTrack> = tracks.iter().map(|t| repeat_track(t, &lp)).collect();
            (ext, repeat_root(root, &lp), lp.period)
        }
    };
    let ext_n = ext_root.len();
    let speeds = root.speeds();
    let ext_speeds: Vec<f32> = match looping {
        None => speeds,
        Some(lp) => (0..ext_n).map(|i| speeds[i % lp.period]).collect(),
    };
    let mut strides = StrideTable::default();
    let mut trajectories = FootTrajectories {
        feet,
        frames: n,
        stride: vec![0; feet * n],
        samples: vec![TrajectorySample::default(); feet * n],
    };
    let mut plants_out = Vec::with_capacity(feet);
    for foot in 0..feet {
        let s = leg_length(clip, foot) / REFERENCE_LEG_LENGTH;
        let plants = detect_plants(
            &ext_tracks[foot],
            &ext_speeds,
            fps,
            leg_length(clip, foot),
            &options.contacts,
        );
        let stationary_length = options.stationary_length * s;
        foot_strides(
            foot,
            &ext_tracks[foot],
            &mut tracks[foot],
            &plants,
            &ext_root,
            fps,
            stationary_length,
            offset,
            n,
            looping.is_some(),
            &mut strides,
            &mut trajectories,
        );
        // Plants reported in clip frames: those whose stance lies in the clip.
        plants_out.push(
            plants
                .iter()
                .filter(|p| p.stance >= offset && p.stance < offset + n)
                .map(|p| Plant {
                    start: p.start.saturating_sub(offset).min(n - 1),
                    end: p.end.saturating_sub(offset).min(n - 1),
                    stance: p.stance - offset,
                    land: p.land.saturating_sub(offset).min(n - 1),
                    lift: p.lift.saturating_sub(offset).min(n - 1),
                    ..*p
                })
                .collect(),
        );
        debug_assert!(ext_n >= n);
    }
    ClipAnalysis {
        footbase: tracks,
        plants: plants_out,
        strides,
        trajectories,
        looping,
    }
}

fn root_frames(root: &RootMotion, range: std::ops::Range<usize>) -> Vec<Footstep> {
    range
        .map(|f| Footstep {
            position: root.position[f],
            yaw: root.yaw[f],
        })
        .collect()
}

fn repeat_root(root: &RootMotion, lp: &LoopInfo) -> Vec<Footstep> {
    let p = lp.period;
    let one = root_frames(root, 0..p);
    (-1..=1)
        .flat_map(|c| one.iter().map(move |fs| lp.apply(c, *fs)))
        .collect()
}

fn repeat_track(t: &FootbaseTrack, lp: &LoopInfo) -> FootbaseTrack {
    let p = lp.period;
    let mut out = FootbaseTrack::default();
    for c in -1..=1 {
        for f in 0..p {
            let fs = lp.apply(
                c,
                Footstep {
                    position: t.position[f],
                    yaw: t.yaw[f],
                },
            );
            out.position.push(fs.position);
            out.yaw.push(fs.yaw);
            let swing = lp.apply(
                c,
                Footstep {
                    position: t.swing_point[f],
                    yaw: 0.0,
                },
            );
            out.swing_point.push(swing.position);
            out.heel_height.push(t.heel_height[f]);
            out.toe_height.push(t.toe_height[f]);
            out.balance.push(t.balance[f]);
        }
    }
    out
}

/// The footbase of sequence frame `f` in the air between `a` and `b`: the ankle plus its
/// offset from the footbase at lift-off, blended over the swing to its offset at the
/// strike (the yaw likewise). Johansen's footbase jumps back and forth in the air while
/// the foot pitches (its heel/toe balance flips, and its heel-to-toe heading turns over
/// when the foot points down): scaled and turned by a retargeted stride, those jumps would
/// show in the foot. This footbase moves as smoothly as the ankle and meets the plants'
/// footbases at both ends of the swing. `None` when neither end is a plant.
fn swing_footbase(track: &FootbaseTrack, a: ChainStep, b: ChainStep, f: usize) -> Option<Footstep> {
    let n = track.frames().min(track.swing_point.len());
    let offset_at = |g: usize| (track.position[g] - track.swing_point[g], track.yaw[g]);
    let (offset, yaw) = match (a.plant.map(|p| p.end), b.plant.map(|p| p.start)) {
        (Some(off), Some(strike)) if off < strike && strike < n => {
            let x = ((f as f32 - off as f32) / (strike - off) as f32).clamp(0.0, 1.0);
            let w = x * x * (3.0 - 2.0 * x);
            let (oa, ya) = offset_at(off);
            let (ob, yb) = offset_at(strike);
            (oa.lerp(ob, w), crate::anim::stride::lerp_angle(ya, yb, w))
        }
        (None, Some(strike)) if strike < n => offset_at(strike),
        (Some(off), None) if off < n => offset_at(off),
        _ => return None,
    };
    let position = *track.swing_point.get(f)? + offset;
    (position.is_finite() && yaw.is_finite()).then_some(Footstep { position, yaw })
}

/// A footstep of the stride chain: a plant, or a virtual footstep at a clip end.
#[derive(Debug, Clone, Copy)]
struct ChainStep {
    footstep: Footstep,
    frame: usize,
    plant: Option<Plant>,
}

#[allow(clippy::too_many_arguments)]
fn foot_strides(
    foot: usize,
    track: &FootbaseTrack,
    clip_track: &mut FootbaseTrack,
    plants: &[Plant],
    root: &[Footstep],
    fps: f32,
    stationary_length: f32,
    offset: usize,
    clip_frames: usize,
    looping: bool,
    strides: &mut StrideTable,
    traj: &mut FootTrajectories,
) {
    let n = track.frames();
    if n == 0 {
        // A clip without frames has no strides.
        return;
    }
    let at = |f: usize| Footstep {
        position: track.position[f],
        yaw: track.yaw[f],
    };
    let mut chain: Vec<ChainStep> = Vec::new();
    let starts_planted = plants.first().is_some_and(|p| p.start == 0);
    let ends_planted = plants.last().is_some_and(|p| p.end == n - 1);
    if !starts_planted {
        chain.push(ChainStep {
            footstep: at(0),
            frame: 0,
            plant: None,
        });
    }
    chain.extend(plants.iter().map(|p| ChainStep {
        footstep: Footstep {
            position: p.position,
            yaw: p.yaw,
        },
        frame: p.stance,
        plant: Some(*p),
    }));
    if !ends_planted {
        chain.push(ChainStep {
            footstep: at(n - 1),
            frame: n - 1,
            plant: None,
        });
    }
    if chain.len() == 1 {
        chain.push(chain[0]);
    }
    let first_stride = strides.len();
    // Which chain stride each sequence frame belongs to.
    let stride_of = |f: usize| -> usize {
        let k = chain.partition_point(|c| c.frame <= f);
        k.saturating_sub(1).min(chain.len() - 2)
    };
    let clip_range = offset..offset + clip_frames;
    let first_needed = stride_of(clip_range.start);
    let last_needed = stride_of(clip_range.end - 1);
    for k in first_needed..=last_needed {
        let (a, b) = (chain[k], chain[k + 1]);
        let d = b.footstep.position - a.footstep.position;
        let length = Vec3::new(d.x, 0.0, d.z).length();
        let mut f = 0u8;
        if length < stationary_length {
            f |= flags::STATIONARY;
        }
        if a.plant.is_none() && k == 0 {
            f |= flags::PARTIAL_START;
        }
        if b.plant.is_none() && k + 2 == chain.len() {
            f |= flags::PARTIAL_END;
        }
        let (start, end) = (
            a.frame as i64 - offset as i64,
            b.frame as i64 - offset as i64,
        );
        if looping && (start < 0 || end >= clip_frames as i64) {
            f |= flags::WRAPS;
        }
        let rel = |fs: Footstep, frame: usize| -> Footstep {
            let r = root[frame.min(root.len() - 1)];
            Footstep {
                position: yaw_quat(r.yaw).inverse() * (fs.position - r.position),
                yaw: wrap_angle(fs.yaw - r.yaw),
            }
        };
        let shift = |x: usize| x as f32 - offset as f32;
        let pa = a.plant;
        let pb = b.plant;
        strides.foot.push(foot as u8);
        strides.start.push(start as i32);
        strides.end.push(end as i32);
        strides.prev.push(a.footstep);
        strides.next.push(b.footstep);
        strides.end_offset.push(rel(b.footstep, b.frame));
        strides.start_offset.push(rel(a.footstep, a.frame));
        strides.length.push(length);
        strides.duration.push((b.frame - a.frame) as f32 / fps);
        strides.flags.push(f);
        strides.lift.push(shift(pa.map_or(a.frame, |p| p.lift)));
        strides.off.push(shift(pa.map_or(a.frame, |p| p.end)));
        strides.strike.push(shift(pb.map_or(b.frame, |p| p.start)));
        strides.land.push(shift(pb.map_or(b.frame, |p| p.land)));
    }
    // Encode the clip's frames.
    for cf in 0..clip_frames {
        let f = cf + offset;
        let k = stride_of(f);
        let si = first_stride + (k - first_needed);
        let (a, b) = (chain[k], chain[k + 1]);
        let sflags = strides.flags[si] & flags::STATIONARY;
        let in_plant = |p: Option<Plant>| p.is_some_and(|p| p.start <= f && f <= p.end);
        // The clip's own footbase (for a closed loop the last frame is its own, not the
        // next cycle's first); in the air, one that moves with the ankle.
        let mut fb = Footstep {
            position: clip_track.position[cf],
            yaw: clip_track.yaw[cf],
        };
        if !in_plant(a.plant)
            && !in_plant(b.plant)
            && let Some(swing) = swing_footbase(track, a, b, f)
        {
            fb = swing;
            clip_track.position[cf] = swing.position;
            clip_track.yaw[cf] = swing.yaw;
        }
        // The ends of a partial stride are where the foot is at the clip's first or last
        // frame, not plants: the foot there is free (it may be in the air).
        let (p, fl) = if in_plant(a.plant) {
            (0.0, flags::PLANTED_PREV)
        } else if in_plant(b.plant) {
            (1.0, flags::PLANTED_NEXT)
        } else if a.plant.is_none() && f <= a.frame {
            (0.0, 0)
        } else if b.plant.is_none() && f >= b.frame {
            (1.0, 0)
        } else if sflags != 0 {
            // Time-based progression from lift-off to strike.
            let off = a.plant.map_or(a.frame, |p| p.end) as f32;
            let strike = b.plant.map_or(b.frame, |p| p.start) as f32;
            let u = ((f as f32 - off) / (strike - off).max(1.0)).clamp(0.0, 1.0);
            (u * u * (3.0 - 2.0 * u), 0)
        } else {
            let d = b.footstep.position - a.footstep.position;
            let dh = Vec3::new(d.x, 0.0, d.z);
            let e = fb.position - a.footstep.position;
            (Vec3::new(e.x, 0.0, e.z).dot(dh) / dh.length_squared(), 0)
        };
        traj.stride[foot * clip_frames + cf] = si as u32;
        traj.samples[foot * clip_frames + cf] =
            encode_footbase(&a.footstep, &b.footstep, &fb, p, fl | sflags);
    }
}
