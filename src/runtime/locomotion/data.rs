//! What the runtime needs to know about a database, worked out once when a crowd is made:
//! where each feature group lives, how to normalise a raw query value, the multipliers of
//! the two trajectory schemas, and per skeleton the joints the legs and IK need.

use std::ops::Range;
use std::sync::Arc;

use glam::{Quat, Vec3};

use crate::anim::fk::pose_to_model;
use crate::anim::rotation::yaw_quat;
use crate::anim::stride::Footstep;
use crate::db::Database;
use crate::db::format::{RootColumn, StrideRecord, TrajectoryColumn};
use crate::db::schema::SkeletonInfo;
use crate::error::{Error, Result};

use super::TrajectorySamples;

/// A skeleton of the database, as the pose and IK code walks it.
#[derive(Debug, Clone)]
pub(crate) struct SkeletonRig {
    /// Parent per joint (parents come first).
    pub parents: Vec<Option<usize>>,
    /// Hip, knee and ankle per leg.
    pub chains: Vec<[usize; 3]>,
    /// Per leg: the joints below the ankle (moved rigidly with it by IK).
    pub below_ankle: Vec<Vec<usize>>,
    /// Per leg: the heel and toe sole points (joint, offset in its space).
    pub soles: Vec<[(usize, Vec3); 2]>,
    /// Per leg: hip to knee plus knee to ankle (their rest offsets; a controller foot's,
    /// measured on a posed frame), metres.
    pub leg_lengths: Vec<f32>,
    /// Per leg: the foot's length from its footbase (the heel side) to the toe along the
    /// footbase's yaw, metres (0 for a paw).
    pub foot_lengths: Vec<f32>,
    /// Per leg: the ankle is an IK-controller bone, not under the knee (it is then placed,
    /// not carried by the knee).
    pub controllers: Vec<bool>,
    /// Joints without a parent.
    pub roots: Vec<usize>,
    /// Roots that only hold animated children (a ground-level or capture-space reference
    /// above the hips), with those children: the pose puts such a root at the character's
    /// root.
    pub reference_roots: Vec<(usize, Vec<usize>)>,
    /// Per joint: its translation is animated (or it is a root), so its bone has no rest
    /// length.
    pub translated: Vec<bool>,
    /// Every joint, in order.
    pub all: Vec<usize>,
    /// The joints the legs need (the leg chains, their ancestors and the joints below the
    /// ankles), in order: all a frame computes when world joint positions are not asked
    /// for.
    pub ik_joints: Vec<usize>,
    /// The first skeleton with the same joint names and parents (a clip and its mirror
    /// image, or one performer's takes): poses of one family match joint by joint.
    pub family: usize,
    /// Per other skeleton of the family (by skeleton index): per joint, the rotation taking
    /// this skeleton's joint frame to the other's (see [`joint_alignment`]).
    pub align_from: Vec<Option<Vec<Quat>>>,
}

impl SkeletonRig {
    /// The rotation taking this skeleton's frame at joint `j` to skeleton `old`'s (identity
    /// outside the family).
    #[inline]
    pub fn alignment(&self, old: usize, j: usize) -> Quat {
        self.align_from
            .get(old)
            .and_then(|a| a.as_ref())
            .and_then(|a| a.get(j).copied())
            .unwrap_or(Quat::IDENTITY)
    }
}

/// The rotation taking skeleton `new`'s frame at joint `j` to skeleton `old`'s. Skeletons of
/// one family (the same joints) may set their joint frames up differently: a mirror image
/// reflects every rest offset, and a rig's left and right joints may have frames turned
/// about the bone (Bandai's feet). The rest offsets of `j`'s children fix the bone's
/// direction (two children fix the whole frame); the twist about a single bone comes from
/// the joints' mean orientations in character space over the skeletons' clips
/// (`mean_old`, `mean_new`), which agree for the same motion played by either skeleton.
pub(crate) fn joint_alignment(
    old: &SkeletonInfo,
    new: &SkeletonInfo,
    mean_old: Quat,
    mean_new: Quat,
    j: usize,
) -> Quat {
    let guess = (mean_old.inverse() * mean_new).normalize();
    let offset = |s: &SkeletonInfo, c: usize| Vec3::from_array(s.joints[c].offset);
    let (mut first, mut second) = (None::<usize>, None::<usize>);
    for (c, joint) in new.joints.iter().enumerate() {
        if joint.parent != Some(j) || offset(new, c).length_squared() < 1e-12 {
            continue;
        }
        let len = offset(new, c).length_squared();
        match first {
            Some(f) if offset(new, f).length_squared() >= len => {
                if second.is_none_or(|s| offset(new, s).length_squared() < len) {
                    second = Some(c);
                }
            }
            _ => {
                second = first;
                first = Some(c);
            }
        }
    }
    let Some(f) = first else {
        return if guess.is_finite() {
            guess
        } else {
            Quat::IDENTITY
        };
    };
    let (a0, b0) = (
        offset(old, f).normalize_or_zero(),
        offset(new, f).normalize_or_zero(),
    );
    if a0 == Vec3::ZERO {
        return Quat::IDENTITY;
    }
    // Two children fix the twist too: orthonormal frames from both, one onto the other.
    let triad = |u: Vec3, v: Vec3| -> Option<glam::Mat3> {
        let w = u.cross(v);
        (w.length_squared() > 1e-4).then(|| {
            let w = w.normalize();
            glam::Mat3::from_cols(u, w.cross(u), w)
        })
    };
    if let Some(s) = second
        && let (Some(ta), Some(tb)) = (
            triad(a0, offset(old, s).normalize_or_zero()),
            triad(b0, offset(new, s).normalize_or_zero()),
        )
    {
        return Quat::from_mat3(&(ta * tb.transpose())).normalize();
    }
    if !guess.is_finite() {
        return Quat::from_rotation_arc(b0, a0);
    }
    // One child: the mean orientations' rotation, turned so the bone lies exactly on the
    // other skeleton's.
    (Quat::from_rotation_arc((guess * b0).normalize(), a0) * guess).normalize()
}

/// A database ready for locomotion: the database (owned or shared through `Arc`, its
/// search index baked in), validated once, with what the frame loop derives from them (feature
/// normalisation, leg rigs, skeleton alignments). A [`Crowd`](super::Crowd) is made from one.
#[derive(Debug)]
pub struct LocomotionData {
    pub(crate) db: Arc<Database>,
    pub(crate) dims: usize,
    pub(crate) legs: usize,
    pub(crate) trajectory: Range<usize>,
    pub(crate) facing: Range<usize>,
    pub(crate) time: Range<usize>,
    pub(crate) distances: Vec<f32>,
    pub(crate) times: Vec<f32>,
    /// `mean[d]` and `factor[d]`: stored = (raw − mean) × factor.
    pub(crate) mean: Vec<f32>,
    pub(crate) factor: Vec<f32>,
    pub(crate) multipliers_distance: Vec<f32>,
    pub(crate) multipliers_time: Vec<f32>,
    pub(crate) skeletons: Vec<SkeletonRig>,
    pub(crate) max_joints: usize,
    pub(crate) stop_speed: f32,
    /// Whether any clip comes to a stop from walking (a finite stop distance on a frame
    /// moving faster than twice the stop speed): without one a character stopping at its
    /// goal brakes by speed control and settles on a frame with every foot planted.
    pub(crate) has_stops: bool,
}

impl LocomotionData {
    /// Reads what the runtime needs from `db` and checks every value the frame loop reads
    /// (indices in range, values finite and in their domain; the trajectory groups, 1 to 8
    /// legs, the search index's slot maps).
    ///
    /// The library owns (or shares) the database: pass it by value, or an `Arc` to share
    /// it with other libraries or threads.
    pub fn new(db: impl Into<Arc<Database>>) -> Result<LocomotionData> {
        let db = db.into();
        validate(&db)?;
        let schema = db.schema();
        let group = |name: &str| -> Result<Range<usize>> {
            schema
                .group(name)
                .map(|g| g.start..g.end)
                .ok_or_else(|| Error::InvalidArgument(format!("the database has no {name}")))
        };
        let trajectory = group("trajectory_position")?;
        let facing = group("trajectory_facing")?;
        let time = group("time_position")?;
        let legs = db.legs();
        if legs == 0 || legs > 8 || db.frames() == 0 {
            return Err(Error::InvalidArgument(format!(
                "locomotion needs 1 to 8 legs and some frames (the database has {legs} legs, {} frames)",
                db.frames()
            )));
        }
        let dims = db.dims();
        let mut factor = vec![1.0; dims];
        for g in &schema.groups {
            for f in &mut factor[g.start..g.end] {
                *f = g.folded_weight / g.scale;
            }
        }
        let multipliers_distance = schema.default_multipliers();
        let mut multipliers_time = multipliers_distance.clone();
        // The time schema: the time samples take the place of both distance groups, with
        // the trajectory position group's weight.
        let w = schema
            .group("trajectory_position")
            .map(|g| g.folded_weight * g.default_multiplier.sqrt())
            .unwrap_or(1.0);
        let tw = schema
            .group("time_position")
            .map(|g| g.folded_weight)
            .unwrap_or(1.0);
        for d in trajectory.clone().chain(facing.clone()) {
            multipliers_time[d] = 0.0;
        }
        for d in time.clone() {
            multipliers_time[d] = (w / tw) * (w / tw);
        }
        let skeletons: Vec<SkeletonRig> = schema
            .skeletons
            .iter()
            .map(|s| {
                let parents: Vec<Option<usize>> = s.joints.iter().map(|j| j.parent).collect();
                let chains: Vec<[usize; 3]> = s.legs.iter().map(|l| l.chain).collect();
                let below_ankle = chains
                    .iter()
                    .map(|c| {
                        let mut inside = vec![false; parents.len()];
                        inside[c[2]] = true;
                        let mut out = Vec::new();
                        for j in 0..parents.len() {
                            if let Some(p) = parents[j]
                                && inside[p]
                            {
                                inside[j] = true;
                                out.push(j);
                            }
                        }
                        out
                    })
                    .collect();
                let mut needed = vec![false; parents.len()];
                for below in &below_ankle {
                    for &j in below {
                        needed[j] = true;
                    }
                }
                for c in &chains {
                    for &j in c {
                        let mut k = Some(j);
                        while let Some(i) = k {
                            needed[i] = true;
                            k = parents[i];
                        }
                    }
                }
                let soles = s
                    .legs
                    .iter()
                    .map(|l| {
                        [
                            (l.heel.joint, Vec3::from_array(l.heel.offset)),
                            (l.toe_tip.joint, Vec3::from_array(l.toe_tip.offset)),
                        ]
                    })
                    .collect();
                // (A controller foot's shin is measured on a posed frame below: its offset is
                // from the joint it hangs from, not from the knee.)
                let leg_lengths = chains
                    .iter()
                    .map(|c| {
                        let o = |j: usize| Vec3::from_array(s.joints[j].offset).length();
                        o(c[1]) + o(c[2])
                    })
                    .collect();
                let controllers = chains
                    .iter()
                    .map(|c| !is_under(&parents, c[2], c[1]))
                    .collect();
                let reference_roots = (0..parents.len())
                    .filter(|&r| parents[r].is_none())
                    .filter_map(|r| {
                        let children: Vec<usize> = (0..parents.len())
                            .filter(|&c| parents[c] == Some(r))
                            .collect();
                        (!children.is_empty() && children.iter().all(|&c| s.joints[c].translated))
                            .then_some((r, children))
                    })
                    .collect();
                let foot_lengths = s.legs.iter().map(|l| l.foot_length).collect();
                SkeletonRig {
                    reference_roots,
                    leg_lengths,
                    foot_lengths,
                    controllers,
                    family: 0,
                    align_from: Vec::new(),
                    roots: (0..parents.len())
                        .filter(|&j| parents[j].is_none())
                        .collect(),
                    translated: s
                        .joints
                        .iter()
                        .map(|j| j.translated || j.parent.is_none())
                        .collect(),
                    soles,
                    all: (0..parents.len()).collect(),
                    ik_joints: (0..parents.len()).filter(|&j| needed[j]).collect(),
                    parents,
                    chains,
                    below_ankle,
                }
            })
            .collect();
        let mut skeletons = skeletons;
        for (i, rig) in skeletons.iter_mut().enumerate() {
            controller_shins(&db, i, rig);
            let me = &schema.skeletons[i];
            rig.family = (0..i)
                .find(|&k| schema.skeletons[k].same_joints(me))
                .unwrap_or(i);
        }
        if skeletons.iter().any(|s| s.chains.len() != legs) {
            return Err(Error::InvalidArgument(
                "every skeleton of the database needs one rig leg per database leg".into(),
            ));
        }
        let max_joints = skeletons.iter().map(|s| s.parents.len()).max().unwrap_or(0);
        let (distances, times, mean) = (
            schema.distances.clone(),
            schema.times.clone(),
            schema.mean.clone(),
        );
        let stop_speed = schema.stop_speed;
        // A clip that comes to a stop from walking (a finite stop distance on a moving
        // frame): an idle clip, or one slow only in its last frames, does not count.
        let has_stops = db.stop_distance()[..db.frames()]
            .iter()
            .zip(db.speed())
            .any(|(d, &v)| d.is_finite() && v > 2.0 * stop_speed.max(0.05));
        let mut lib = LocomotionData {
            db,
            dims,
            legs,
            trajectory,
            facing,
            time,
            distances,
            times,
            mean,
            factor,
            multipliers_distance,
            multipliers_time,
            skeletons,
            max_joints,
            stop_speed,
            has_stops,
        };
        lib.align_families();
        Ok(lib)
    }

    /// The database (an `Arc`: clone it to share the database).
    pub fn database(&self) -> &Arc<Database> {
        &self.db
    }

    /// Fills every skeleton's frame alignments to the others of its family.
    fn align_families(&mut self) {
        let n = self.skeletons.len();
        let shared = (0..n).any(|i| {
            (0..n).any(|k| k != i && self.skeletons[k].family == self.skeletons[i].family)
        });
        if !shared {
            return;
        }
        let means: Vec<Vec<Quat>> = (0..n).map(|s| self.mean_rotations(s)).collect();
        let schema = self.db.schema();
        for new in 0..n {
            let align = (0..n)
                .map(|old| {
                    (old != new && self.skeletons[old].family == self.skeletons[new].family).then(
                        || {
                            (0..self.skeletons[new].parents.len())
                                .map(|j| {
                                    joint_alignment(
                                        &schema.skeletons[old],
                                        &schema.skeletons[new],
                                        means[old][j],
                                        means[new][j],
                                        j,
                                    )
                                })
                                .collect()
                        },
                    )
                })
                .collect();
            self.skeletons[new].align_from = align;
        }
    }

    /// The mean character-space rotation of every joint of skeleton `s` over up to about
    /// 2000 of its clips' frames (quaternions summed on one hemisphere, normalised).
    fn mean_rotations(&self, s: usize) -> Vec<Quat> {
        let rig = &self.skeletons[s];
        let joints = rig.parents.len();
        let clips: Vec<usize> = (0..self.db.clips().len())
            .filter(|&c| self.clip_span(c).skeleton == s)
            .collect();
        let total: usize = clips.iter().map(|&c| self.clip_span(c).frames).sum();
        let every = (total / 2000).max(1);
        let mut sum = vec![glam::Vec4::ZERO; joints];
        let (mut rot, mut pos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
        let (mut grot, mut gpos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
        let mut k = 0usize;
        for &c in &clips {
            let span = self.clip_span(c);
            for f in 0..span.frames {
                k += 1;
                if !k.is_multiple_of(every) || self.db.pose(c, f, &mut rot, &mut pos).is_err() {
                    continue;
                }
                let yaw = self.db.root_column(RootColumn::Yaw)[span.first + f];
                let inv = yaw_quat(-yaw);
                for &r in &rig.roots {
                    rot[r] = inv * rot[r];
                }
                pose_to_model(&rig.parents, &rig.all, &rot, &pos, &mut grot, &mut gpos);
                for j in 0..joints {
                    let q = glam::Vec4::from(grot[j]);
                    let q = if sum[j].dot(q) < 0.0 { -q } else { q };
                    sum[j] += q;
                }
            }
        }
        sum.into_iter()
            .map(|v| {
                if v.length_squared() > 1e-12 {
                    Quat::from_vec4(v.normalize())
                } else {
                    Quat::IDENTITY
                }
            })
            .collect()
    }

    /// The tag mask of `names`: every name must be one of the database's tags when
    /// `strict`, else unknown names are left out.
    pub fn tag_mask(&self, names: &[String], strict: bool) -> Result<u64> {
        let tags = &self.db.schema().tags;
        let mut mask = 0u64;
        for n in names {
            match tags.iter().position(|t| t == n) {
                Some(i) => mask |= 1 << i,
                None if strict => {
                    return Err(Error::InvalidArgument(format!(
                        "the database has no tag {n:?} (it has {})",
                        tags.join(", ")
                    )));
                }
                None => {}
            }
        }
        Ok(mask)
    }

    /// Legs per character.
    pub fn legs(&self) -> usize {
        self.legs
    }

    /// Feature dimensions.
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// The most joints any skeleton has.
    pub fn max_joints(&self) -> usize {
        self.max_joints
    }

    /// Multipliers of a trajectory schema.
    pub(crate) fn multipliers(&self, samples: TrajectorySamples) -> &[f32] {
        match samples {
            TrajectorySamples::Distance => &self.multipliers_distance,
            TrajectorySamples::Time => &self.multipliers_time,
        }
    }

    /// Normalises a raw value of dimension `d`.
    #[inline]
    pub(crate) fn normalise(&self, d: usize, raw: f32) -> f32 {
        (raw - self.mean[d]) * self.factor[d]
    }

    /// The raw value of dimension `d` of `frame`.
    #[inline]
    pub(crate) fn raw(&self, d: usize, frame: usize) -> f32 {
        self.denormalise(d, self.db.feature(frame, d))
    }

    /// The raw value of a normalised value of dimension `d` (the inverse of `normalise`).
    #[inline]
    pub(crate) fn denormalise(&self, d: usize, v: f32) -> f32 {
        let f = self.factor[d];
        if f != 0.0 { v / f + self.mean[d] } else { 0.0 }
    }

    /// The clip record holding `frame`: (clip, first frame, frame count, fps, looping).
    #[inline]
    pub(crate) fn clip_span(&self, clip: usize) -> ClipSpan {
        let c = &self.db.clips()[clip];
        ClipSpan {
            first: c.first_frame.get() as usize,
            frames: c.frames.get() as usize,
            fps: c.fps.get(),
            looping: c.flags.get() & crate::db::format::clip_flags::LOOPING != 0,
            skeleton: c.skeleton.get() as usize,
        }
    }

    /// Root motion (x, z, yaw, distance) at a fractional local time of a clip.
    #[inline]
    pub(crate) fn root_at(&self, span: &ClipSpan, t: f32) -> RootSample {
        let (g0, g1, u) = span.frames_at(t);
        if g1 < g0 {
            // Across a looping clip's seam: on from its last frame by its last step, turned
            // by its last turn (as the bake's loop goes on into its next cycle).
            let (p, yaw, dist) = self.step_on(g0, u);
            return RootSample {
                position: p,
                yaw,
                distance: dist,
            };
        }
        let col = |c: RootColumn| {
            let v = self.db.root_column(c);
            v[g0] + (v[g1] - v[g0]) * u
        };
        RootSample {
            position: Vec3::new(col(RootColumn::X), 0.0, col(RootColumn::Z)),
            yaw: col(RootColumn::Yaw),
            distance: col(RootColumn::Distance),
        }
    }

    /// The distance the clip's root travels from local time `t` to global frame `end`
    /// (which may lie past the clip's end for a looping clip's wrapping stride).
    pub(crate) fn distance_to(&self, span: &ClipSpan, t: f32, end: i64) -> f32 {
        let dist = self.db.root_column(RootColumn::Distance);
        let last = span.first + span.frames - 1;
        let now = self.root_at(span, t).distance;
        let end_local = end - span.first as i64;
        if end_local < span.frames as i64 {
            let e = end.clamp(span.first as i64, last as i64) as usize;
            return (dist[e] - now).max(0.0);
        }
        // Past the end: to the end, then on through the loop (or nothing more for a one-shot
        // clip, whose partial last stride ends at its last frame).
        if !span.looping || span.frames < 2 {
            return (dist[last] - now).max(0.0);
        }
        // (From the seam, when `t` is past the last frame, only what is left of its step.)
        let wrapped = ((end_local - span.frames as i64) as usize).min(span.frames - 1);
        let step = (dist[last] - dist[last - 1]).max(0.0);
        (dist[last] + step - now).max(0.0)
            + (dist[span.first + wrapped] - dist[span.first]).max(0.0)
    }

    /// Where a looping clip's first frame lies when it follows its last one (the next
    /// cycle): its root one step on from the last frame's ([`Self::root_at`] across the
    /// seam). Clip-space values of the first frame go through [`NextCycle::apply`].
    pub(crate) fn next_cycle(&self, span: &ClipSpan) -> NextCycle {
        let first = span.first;
        let (x, z, yaw) = (
            self.db.root_column(RootColumn::X),
            self.db.root_column(RootColumn::Z),
            self.db.root_column(RootColumn::Yaw),
        );
        let (to, next_yaw, _) = self.step_on(first + span.frames - 1, 1.0);
        NextCycle {
            turn: next_yaw - yaw[first],
            from: Vec3::new(x[first], 0.0, z[first]),
            to,
        }
    }

    /// The root `u` of a step on from global frame `last` (the last of a looping clip of
    /// two frames or more): its own last step again, turned by its last turn. Position,
    /// yaw and distance.
    fn step_on(&self, last: usize, u: f32) -> (Vec3, f32, f32) {
        let (x, z, yaw) = (
            self.db.root_column(RootColumn::X),
            self.db.root_column(RootColumn::Z),
            self.db.root_column(RootColumn::Yaw),
        );
        let dist = self.db.root_column(RootColumn::Distance);
        let prev = last.saturating_sub(1);
        let turn = yaw[last] - yaw[prev];
        let step = yaw_quat(turn) * Vec3::new(x[last] - x[prev], 0.0, z[last] - z[prev]);
        (
            Vec3::new(x[last], 0.0, z[last]) + step * u,
            yaw[last] + turn * u,
            dist[last] + (dist[last] - dist[prev]) * u,
        )
    }

    /// Whether stride `b` (at a looping clip's first frames) is stride `a` (at its last)
    /// one cycle on: the same footsteps, a period apart (the bake finds strides over three
    /// cycles, so a stride across the seam is stored once per cycle it starts in).
    pub(crate) fn seam_twins(&self, span: &ClipSpan, a: usize, b: usize) -> bool {
        if !span.looping || a == b {
            return false;
        }
        let (ra, rb) = (self.stride(a), self.stride(b));
        let period = span.frames as i64;
        ra.foot == rb.foot
            && (rb.start.get() as i64 + period - ra.start.get() as i64).abs() <= 1
            && (rb.end.get() as i64 + period - ra.end.get() as i64).abs() <= 1
    }

    /// Stride record `i`.
    #[inline]
    pub(crate) fn stride(&self, i: usize) -> &StrideRecord {
        &self.db.strides()[i]
    }

    /// Decodes the local pose at a fractional local time into `rot` and `pos`, blending the
    /// two neighbouring frames.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn pose_at(
        &self,
        clip: usize,
        span: &ClipSpan,
        t: f32,
        roots: &[usize],
        rot: &mut [Quat],
        pos: &mut [Vec3],
        rot_b: &mut [Quat],
        pos_b: &mut [Vec3],
    ) {
        let (g0, g1, u) = span.frames_at(t);
        let (l0, l1) = (g0 - span.first, g1 - span.first);
        let joints = self.skeletons[span.skeleton].parents.len();
        if self.db.pose(clip, l0, rot, pos).is_err() {
            rot[..joints].fill(Quat::IDENTITY);
            pos[..joints].fill(Vec3::ZERO);
            return;
        }
        if l1 != l0 && u > 1e-4 && self.db.pose(clip, l1, rot_b, pos_b).is_ok() {
            if g1 < g0 {
                // Across a looping clip's seam: the first frame's root joints (clip space)
                // where the next cycle puts them.
                let next = self.next_cycle(span);
                for &j in roots {
                    let fs = next.apply(Footstep {
                        position: pos_b[j],
                        yaw: 0.0,
                    });
                    pos_b[j] = fs.position;
                    rot_b[j] = yaw_quat(next.turn) * rot_b[j];
                }
            }
            for j in 0..joints {
                // Neighbouring frames differ by a few degrees: glam's normalised lerp (on
                // the shorter arc) is as good as a slerp there and much cheaper.
                rot[j] = rot[j].lerp(rot_b[j], u);
                pos[j] = pos[j].lerp(pos_b[j], u);
            }
        }
    }
}

/// The map from a looping clip's first frame (clip space) to the same frame one cycle on,
/// after its last ([`LocomotionData::next_cycle`]): a turn about the first frame's root and
/// a move to where the next cycle's root is.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NextCycle {
    /// Yaw change, radians.
    pub turn: f32,
    /// The first frame's root (clip space, y = 0).
    pub from: Vec3,
    /// The next cycle's root there.
    pub to: Vec3,
}

impl NextCycle {
    /// A first-cycle footstep (clip space) in the next cycle.
    pub fn apply(&self, fs: Footstep) -> Footstep {
        let d = fs.position - self.from;
        Footstep {
            position: yaw_quat(self.turn) * Vec3::new(d.x, 0.0, d.z)
                + Vec3::new(self.to.x, fs.position.y, self.to.z),
            yaw: fs.yaw + self.turn,
        }
    }
}

/// A clip's frame range and timing.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ClipSpan {
    pub first: usize,
    pub frames: usize,
    pub fps: f32,
    pub looping: bool,
    pub skeleton: usize,
}

impl ClipSpan {
    /// The two global frames around local time `t` and the blend between them. A looping
    /// clip's first frame follows its last: between them (the seam) this returns (last
    /// frame, first frame, blend), the second frame lower than the first
    /// ([`LocomotionData::root_at`] and the pose carry the first frame on through
    /// [`LocomotionData::next_cycle`]); a one-shot clip holds its last frame.
    #[inline]
    pub fn frames_at(&self, t: f32) -> (usize, usize, f32) {
        let last = (self.frames - 1) as f32;
        let seam = self.looping && self.frames > 1;
        let end = if seam { self.frames as f32 } else { last };
        let t = if t.is_finite() {
            t.clamp(0.0, end)
        } else {
            0.0
        };
        let i = t.floor();
        let u = t - i;
        let i = i as usize;
        if i + 1 >= self.frames {
            return if seam && u > 0.0 && i + 1 == self.frames {
                (self.first + i, self.first, u)
            } else {
                (
                    self.first + self.frames - 1,
                    self.first + self.frames - 1,
                    0.0,
                )
            };
        }
        (self.first + i, self.first + i + 1, u)
    }

    /// Last local time.
    #[inline]
    pub fn last(&self) -> f32 {
        (self.frames - 1) as f32
    }
}

/// The clip's root at a moment (clip space, y = 0).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RootSample {
    pub position: Vec3,
    pub yaw: f32,
    pub distance: f32,
}

/// Checks what the frame loop reads from a database before it reads it: every index in
/// range and every value it computes with finite, so a damaged file is an error here and
/// never a panic or a NaN later (checksums, `Database::verify`, catch damage too; this
/// catches what a checksum cannot, a file written wrong).
/// The largest animated joint translation a database may hold, metres.
const MAX_TRANSLATION: f32 = 1e5;

/// The largest value a stride record may hold: footstep positions (metres) and yaws
/// (radians, unwrapped), event frames, length and duration.
const MAX_STRIDE_VALUE: f32 = 1e8;

/// Whether joint `child` is below joint `ancestor` (`parents`: parent per joint).
fn is_under(parents: &[Option<usize>], child: usize, ancestor: usize) -> bool {
    let mut p = parents.get(child).copied().flatten();
    while let Some(a) = p {
        if a == ancestor {
            return true;
        }
        p = parents.get(a).copied().flatten();
    }
    false
}

/// A controller foot's leg length: hip to knee to controller in the first frame of
/// skeleton `skeleton`'s first clip (the controller's rest offset is from the joint it
/// hangs from, so the rest offsets do not say how far it is from the knee).
fn controller_shins(db: &Database, skeleton: usize, rig: &mut SkeletonRig) {
    if !rig.controllers.iter().any(|&c| c) {
        return;
    }
    let Some(clip) = db
        .clips()
        .iter()
        .position(|c| c.skeleton.get() as usize == skeleton)
    else {
        return;
    };
    let n = rig.parents.len();
    let (mut rot, mut pos) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
    if db.pose(clip, 0, &mut rot, &mut pos).is_err() {
        return;
    }
    let (mut model_rot, mut model_pos) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
    pose_to_model(
        &rig.parents,
        &rig.all,
        &rot,
        &pos,
        &mut model_rot,
        &mut model_pos,
    );
    for (leg, &[hip, knee, ankle]) in rig.chains.iter().enumerate() {
        let length =
            model_pos[hip].distance(model_pos[knee]) + model_pos[knee].distance(model_pos[ankle]);
        if rig.controllers[leg] && length.is_finite() && length > 0.0 {
            rig.leg_lengths[leg] = length;
        }
    }
}

fn validate(db: &Database) -> Result<()> {
    let bad = |what: String| Err(Error::InvalidArgument(format!("damaged database: {what}")));
    let schema = db.schema();
    let frames = db.frames();
    for (s, sk) in schema.skeletons.iter().enumerate() {
        let n = sk.joints.len();
        if n == 0 {
            return bad(format!("skeleton {s} has no joints"));
        }
        for (j, joint) in sk.joints.iter().enumerate() {
            if joint.parent.is_some_and(|p| p >= j) {
                return bad(format!(
                    "skeleton {s} joint {j}: parent {:?} does not come first",
                    joint.parent
                ));
            }
            if !joint
                .offset
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_TRANSLATION)
            {
                return bad(format!("skeleton {s} joint {j}: offset {:?}", joint.offset));
            }
        }
        let parents: Vec<Option<usize>> = sk.joints.iter().map(|j| j.parent).collect();
        for (l, leg) in sk.legs.iter().enumerate() {
            let joints = leg
                .chain
                .iter()
                .copied()
                .chain(leg.toe)
                .chain([leg.heel.joint, leg.toe_tip.joint]);
            for j in joints {
                if j >= n {
                    return bad(format!("skeleton {s} leg {l}: joint {j} of {n}"));
                }
            }
            // The two-bone IK turns the hip and the knee and puts the ankle where the knee's
            // turn carries it, so the knee must turn with the hip. The ankle may be under the
            // knee or an IK-controller bone elsewhere (the robot's feet hang from the root):
            // either way it is placed in the world and its local pose follows from there.
            let [hip, knee, _] = leg.chain;
            if hip < n && knee < n && !is_under(&parents, knee, hip) {
                return Err(Error::Unsupported(format!(
                    "skeleton {s} leg {}: its knee `{}` is not under its hip `{}`: the runtime's \
                     two-bone leg IK turns the knee with the hip",
                    leg.name, sk.joints[knee].name, sk.joints[hip].name
                )));
            }
            let points = leg.heel.offset.iter().chain(&leg.toe_tip.offset);
            let sane = |v: f32| v.is_finite() && v.abs() <= 1e3;
            if !points.copied().all(sane) || !sane(leg.foot_length) {
                return bad(format!("skeleton {s} leg {l}: sole points not finite"));
            }
        }
    }
    let mut covered = 0usize;
    for (c, clip) in db.clips().iter().enumerate() {
        let (first, n) = (clip.first_frame.get() as usize, clip.frames.get() as usize);
        if n == 0 || first != covered || first + n > frames {
            return bad(format!(
                "clip {c}: frames {first}..{} of {frames}",
                first + n
            ));
        }
        covered = first + n;
        if clip.skeleton.get() as usize >= schema.skeletons.len() {
            return bad(format!("clip {c}: skeleton {}", clip.skeleton.get()));
        }
        let fps = clip.fps.get();
        if !(fps.is_finite() && fps > 0.0 && fps <= 10_000.0) {
            return bad(format!("clip {c}: {fps} frames per second"));
        }
        // The animated translations (the rotations decode to unit quaternions whatever
        // their bytes): a NaN there made every joint of the clip NaN.
        let sk = &schema.skeletons[clip.skeleton.get() as usize];
        let count = sk.translated_joints().count();
        for (k, t) in db.animated_translations(c)?.enumerate() {
            if !t.is_finite() || t.abs().max_element() > MAX_TRANSLATION {
                let (f, j) = (
                    k / count,
                    sk.translated_joints().nth(k % count).unwrap_or(0),
                );
                return bad(format!("clip {c} frame {f}: joint {j} translation {t}"));
            }
        }
    }
    if covered != frames {
        return bad(format!("the clips cover {covered} of {frames} frames"));
    }
    // Values in their domain, not only finite: a damaged byte can make a finite 1e25 that
    // turns into NaN three operations later.
    let within = |v: f32, limit: f32| v.is_finite() && v.abs() <= limit;
    for c in RootColumn::ALL {
        if let Some(f) = db.root_column(c)[..frames]
            .iter()
            .position(|&v| !within(v, MAX_TRANSLATION * 10.0))
        {
            return bad(format!("root motion column {c:?} at frame {f}"));
        }
    }
    // The search index's slot maps: each frame's features are read through them.
    let index = db.index();
    let slot_frame = index.slot_frame();
    for (f, &slot) in index.frame_slot()[..frames].iter().enumerate() {
        if slot_frame.get(slot as usize) != Some(&(f as u32)) {
            return bad(format!("search index: frame {f} has no slot"));
        }
    }
    let strides = db.strides();
    for (i, st) in strides.iter().enumerate() {
        let values = st
            .prev
            .iter()
            .chain(&st.next)
            .chain(&st.end_offset)
            .chain(&st.events)
            .map(|v| v.get())
            .chain([st.length.get(), st.duration.get()]);
        if st.foot.get() as usize >= db.legs()
            || !values.clone().all(|v| within(v, MAX_STRIDE_VALUE))
        {
            return bad(format!("stride {i}"));
        }
    }
    for leg in 0..db.legs() {
        if let Some(f) = db.trajectory_strides(leg)[..frames]
            .iter()
            .position(|&s| s as usize >= strides.len())
        {
            return bad(format!("leg {leg} frame {f}: stride index out of range"));
        }
        // Progression, offset x y z (metres), rotation offset (radians).
        for (col, limit) in [
            (TrajectoryColumn::Progression, 100.0),
            (TrajectoryColumn::OffsetX, 1e3),
            (TrajectoryColumn::OffsetY, 1e3),
            (TrajectoryColumn::OffsetZ, 1e3),
            (TrajectoryColumn::Rotation, 100.0),
        ] {
            if let Some(f) = db.trajectory_column(col, leg)[..frames]
                .iter()
                .position(|&v| !within(v, limit))
            {
                return bad(format!("leg {leg} frame {f}: trajectory column {col:?}"));
            }
        }
    }
    Ok(())
}
