//! Motion-matching features and filter channels of one analysed clip.
//!
//! Per frame, in character space (the simulation bone's frame at that frame):
//!
//! | group | dims per item | what |
//! |---|---|---|
//! | `trajectory_position` | 2 per distance | where the root is after travelling each sample distance along the clip's path (x, z) |
//! | `trajectory_facing` | 2 per distance | its heading there (sin, cos of the yaw relative to now) |
//! | `time_position` | 2 per time | where the root is after each sample time (x, z); baked with weight 0 by default |
//! | `foot_position` | 3 per leg | footbase position |
//! | `foot_velocity` | 3 per leg | footbase velocity |
//! | `hip_velocity` | 3 | velocity of the middle of the legs' upper joints |
//! | `stride_phase` | 2 per leg | sin, cos of 2π × the stride's time fraction (stance to stance): 0.99 and 0.01 are neighbours |
//! | `planted` | 1 per leg | 1 while the foot rests on a footstep |
//!
//! **Why distances 0.5, 1 and 2 m.** Distance samples (the talk's change from time samples)
//! describe the path independently of speed, so a clip slowed down or stopped at a goal
//! still matches the same path. 0.5 m is under half a stride (the next footstep), 1 m about
//! one stride at walking pace (1.0 to 1.4 m across the corpus), and 2 m sees a turn or a stop
//! coming early enough to pick a clip that starts it: at 1.3 m/s they lie 0.4, 0.8 and 1.5 s
//! ahead, at 3.5 m/s 0.14, 0.29 and 0.57 s. When the clip's path ends before a sample
//! distance, the sample is extrapolated along the end velocity (or the final heading when
//! the clip ends standing) and the frame is flagged.

use glam::Vec3;

use crate::anim::rotation::yaw_quat;
use crate::anim::stride::flags as stride_flags;
use crate::db::format::frame_flags;
use crate::offline::ImportedClip;
use crate::offline::strides::{ClipAnalysis, runs_in_air};

/// Which features to compute and how to weight them (the bake configuration).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Trajectory sample distances, metres (at most 8).
    pub distances: Vec<f32>,
    /// Time sample offsets, seconds (at most 8).
    pub times: Vec<f32>,
    /// Group weights (see the module docs for group names).
    pub weights: GroupWeights,
    /// Seconds at the end of a one-shot clip flagged `END_ZONE` (not entered by a search).
    pub end_zone: f32,
    /// A search does not enter a clip less than this many seconds before its end zone (or
    /// before frames with one of the bake's frame tags), so what it picks plays at least
    /// that long: the runtime's minimum dwell.
    pub entry_lead: f32,
    /// Root speed below which a clip has stopped, m/s.
    pub stop_speed: f32,
    /// How long the root must stay below `stop_speed` to count as stopped, seconds.
    pub stop_hold: f32,
}

/// Weight per feature group.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroupWeights {
    /// Future positions at the sample distances.
    pub trajectory_position: f32,
    /// Future headings at the sample distances.
    pub trajectory_facing: f32,
    /// Future positions at the sample times.
    pub time_position: f32,
    /// Footbase positions.
    pub foot_position: f32,
    /// Footbase velocities.
    pub foot_velocity: f32,
    /// Hip velocity.
    pub hip_velocity: f32,
    /// Stride phases.
    pub stride_phase: f32,
    /// Planted flags.
    pub planted: f32,
}

impl Default for GroupWeights {
    fn default() -> Self {
        GroupWeights {
            trajectory_position: 1.0,
            trajectory_facing: 1.0,
            time_position: 0.0,
            foot_position: 0.75,
            foot_velocity: 0.5,
            hip_velocity: 0.5,
            stride_phase: 0.5,
            planted: 0.5,
        }
    }
}

impl GroupWeights {
    /// The weight of a group by name.
    pub fn get(&self, group: &str) -> f32 {
        match group {
            "trajectory_position" => self.trajectory_position,
            "trajectory_facing" => self.trajectory_facing,
            "time_position" => self.time_position,
            "foot_position" => self.foot_position,
            "foot_velocity" => self.foot_velocity,
            "hip_velocity" => self.hip_velocity,
            "stride_phase" => self.stride_phase,
            "planted" => self.planted,
            _ => 0.0,
        }
    }
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            distances: vec![0.5, 1.0, 2.0],
            times: vec![0.33, 0.67, 1.0],
            weights: GroupWeights::default(),
            end_zone: 0.25,
            entry_lead: 0.8,
            stop_speed: 0.15,
            stop_hold: 0.25,
        }
    }
}

/// The feature layout for `legs` legs: (group name, column names).
pub fn layout(config: &FeatureConfig, leg_names: &[String]) -> Vec<(&'static str, Vec<String>)> {
    let mut out = Vec::new();
    let per = |items: &[f32], unit: &str, a: &str, b: &str| -> Vec<String> {
        items
            .iter()
            .flat_map(|v| [format!("{a}@{v}{unit}"), format!("{b}@{v}{unit}")])
            .collect()
    };
    out.push(("trajectory_position", per(&config.distances, "m", "x", "z")));
    out.push((
        "trajectory_facing",
        per(&config.distances, "m", "facing_sin", "facing_cos"),
    ));
    out.push(("time_position", per(&config.times, "s", "x", "z")));
    let legs = |fields: &[&str]| -> Vec<String> {
        leg_names
            .iter()
            .flat_map(|l| fields.iter().map(move |f| format!("{l}.{f}")))
            .collect()
    };
    out.push(("foot_position", legs(&["x", "y", "z"])));
    out.push(("foot_velocity", legs(&["vx", "vy", "vz"])));
    out.push((
        "hip_velocity",
        vec!["hip.vx".into(), "hip.vy".into(), "hip.vz".into()],
    ));
    out.push(("stride_phase", legs(&["phase_sin", "phase_cos"])));
    out.push(("planted", legs(&["planted"])));
    out
}

/// Raw (unnormalised) features and filter channels of one clip.
#[derive(Debug, Clone, Default)]
pub struct ClipFeatures {
    /// Dimensions per frame.
    pub dims: usize,
    /// Features, frame-major: `frame * dims + d`.
    pub values: Vec<f32>,
    /// `frame_flags` bits per frame.
    pub flags: Vec<u32>,
    /// Root distance until the clip stops (+∞ when it never does).
    pub stop_distance: Vec<f32>,
    /// Root speed.
    pub speed: Vec<f32>,
}

/// A root path that can be sampled at any distance or time from a frame: the clip's own
/// root, repeated through its loop for looping clips.
struct PathTrack {
    position: Vec<Vec3>,
    yaw: Vec<f32>,
    distance: Vec<f32>,
}

impl PathTrack {
    fn new(clip: &ImportedClip, analysis: &ClipAnalysis, reach: f32) -> PathTrack {
        let rm = &clip.root_motion;
        let mut t = PathTrack {
            position: rm.position.clone(),
            yaw: rm.yaw.clone(),
            distance: rm.distance.clone(),
        };
        if let Some(lp) = analysis.looping {
            // Append cycles (through the loop's root motion) until the path reaches `reach`
            // beyond the clip's end, or 64 cycles for loops that hardly move.
            let period = lp.period.min(t.position.len());
            let cycle_pos: Vec<Vec3> = t.position[..period].to_vec();
            let cycle_yaw: Vec<f32> = t.yaw[..period].to_vec();
            if lp.closed {
                t.position.truncate(period);
                t.yaw.truncate(period);
                t.distance.truncate(period);
            }
            let end = t.distance.last().copied().unwrap_or(0.0);
            let (mut q, mut tr, mut dyaw) = (glam::Quat::IDENTITY, Vec3::ZERO, 0.0f32);
            for _ in 0..64 {
                q = yaw_quat(lp.yaw) * q;
                tr = yaw_quat(lp.yaw) * tr + lp.translation;
                dyaw += lp.yaw;
                for f in 0..period {
                    let p = q * cycle_pos[f] + tr;
                    let last = *t.position.last().expect("non-empty");
                    let d = t.distance.last().copied().unwrap_or(0.0) + (p - last).length();
                    t.position.push(p);
                    t.yaw.push(cycle_yaw[f] + dyaw);
                    t.distance.push(d);
                }
                if t.distance.last().copied().unwrap_or(0.0) > end + reach {
                    break;
                }
            }
        }
        t
    }

    /// Root position and yaw after travelling `s` metres from frame `f`; `true` when the
    /// path ended first and the sample was extrapolated.
    fn at_distance(&self, f: usize, s: f32) -> (Vec3, f32, bool) {
        let target = self.distance[f] + s;
        let n = self.distance.len();
        if target <= self.distance[n - 1] {
            let g = self.distance.partition_point(|&d| d < target).max(1);
            let (d0, d1) = (self.distance[g - 1], self.distance[g]);
            let u = if d1 > d0 {
                (target - d0) / (d1 - d0)
            } else {
                1.0
            };
            return (
                self.position[g - 1].lerp(self.position[g], u),
                self.yaw[g - 1] + (self.yaw[g] - self.yaw[g - 1]) * u,
                false,
            );
        }
        let dir = self.end_direction();
        (
            self.position[n - 1] + dir * (target - self.distance[n - 1]),
            self.yaw[n - 1],
            true,
        )
    }

    /// Root position after `dt` seconds from frame `f` (at `fps`).
    fn at_time(&self, f: usize, dt: f32, fps: f32) -> (Vec3, bool) {
        let n = self.position.len();
        let x = f as f32 + dt * fps;
        if x <= (n - 1) as f32 {
            let i = (x.floor() as usize).min(n.saturating_sub(2));
            let u = x - i as f32;
            let j = (i + 1).min(n - 1);
            return (self.position[i].lerp(self.position[j], u), false);
        }
        let v = if n >= 2 {
            (self.position[n - 1] - self.position[n - 2]) * fps
        } else {
            Vec3::ZERO
        };
        (self.position[n - 1] + v * (x - (n - 1) as f32) / fps, true)
    }

    /// Direction of travel at the end (the final heading if the root has stopped).
    fn end_direction(&self) -> Vec3 {
        let n = self.position.len();
        let last = self.position[n - 1];
        for k in (0..n - 1).rev() {
            let d = last - self.position[k];
            if d.length() > 0.01 {
                return Vec3::new(d.x, 0.0, d.z).normalize();
            }
            if n - 1 - k > 30 {
                break;
            }
        }
        yaw_quat(self.yaw[n - 1]) * Vec3::Z
    }
}

/// Computes the raw features and channels of one clip. Legs beyond `analysis.footbase`
/// are not allowed: every clip of a database has the same number of legs.
pub fn clip_features(
    clip: &ImportedClip,
    analysis: &ClipAnalysis,
    config: &FeatureConfig,
) -> ClipFeatures {
    let n = clip.clip.frames();
    let fps = clip.clip.fps() as f32;
    let dt = 1.0 / fps;
    let legs = analysis.footbase.len();
    let rm = &clip.root_motion;
    let max_distance = config.distances.iter().copied().fold(0.0, f32::max);
    let path = PathTrack::new(clip, analysis, max_distance + 0.1);
    let dims = 4 * config.distances.len() + 2 * config.times.len() + 9 * legs + 3;
    let mut out = ClipFeatures {
        dims,
        values: Vec::with_capacity(n * dims),
        flags: late_swing_bits(analysis, legs, n),
        stop_distance: stop_distances(clip, analysis, config),
        speed: rm.speeds(),
    };
    let hips: Vec<Vec3> = (0..n)
        .map(|f| {
            let sum: Vec3 = clip
                .rig
                .legs
                .iter()
                .map(|l| clip.model.translation(l.hip, f))
                .sum();
            sum / clip.rig.legs.len().max(1) as f32
        })
        .collect();
    let velocity = |series: &dyn Fn(usize) -> Vec3, f: usize| -> Vec3 {
        if n < 2 {
            return Vec3::ZERO;
        }
        let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
        (series(b) - series(a)) / ((b - a) as f32 * dt)
    };
    for f in 0..n {
        let inv = yaw_quat(rm.yaw[f]).inverse();
        let origin = rm.position[f];
        let mut flags = out.flags[f];
        let mut row: Vec<f32> = Vec::with_capacity(dims);
        let mut facing = Vec::with_capacity(2 * config.distances.len());
        for (i, &s) in config.distances.iter().enumerate() {
            let (p, yaw, extrapolated) = path.at_distance(f, s);
            let local = inv * (p - origin);
            row.extend([local.x, local.z]);
            let rel = yaw - rm.yaw[f];
            facing.extend([rel.sin(), rel.cos()]);
            if extrapolated {
                flags |= frame_flags::DISTANCE_EXTRAPOLATED
                    | (1 << (frame_flags::SAMPLE_EXTRAPOLATED_SHIFT + i as u32));
            }
        }
        row.extend(facing);
        for &t in &config.times {
            let (p, extrapolated) = path.at_time(f, t, fps);
            let local = inv * (p - origin);
            row.extend([local.x, local.z]);
            if extrapolated {
                flags |= frame_flags::TIME_EXTRAPOLATED;
            }
        }
        for track in &analysis.footbase {
            let local = inv * (track.position[f] - origin);
            row.extend(local.to_array());
        }
        for track in &analysis.footbase {
            let v = inv * velocity(&|g| track.position[g], f);
            row.extend(v.to_array());
        }
        row.extend((inv * velocity(&|g| hips[g], f)).to_array());
        let mut planted_any = false;
        let mut planted = Vec::with_capacity(legs);
        for leg in 0..legs {
            let si = analysis.trajectories.stride_of(leg, f);
            let (start, end) = (analysis.strides.start[si], analysis.strides.end[si]);
            let u = if end > start {
                (f as f32 - start as f32) / (end - start) as f32
            } else {
                0.0
            };
            let a = std::f32::consts::TAU * u;
            row.extend([a.sin(), a.cos()]);
            let s = analysis.trajectories.sample(leg, f);
            let is_planted =
                s.flags & (stride_flags::PLANTED_PREV | stride_flags::PLANTED_NEXT) != 0;
            planted.push(if is_planted { 1.0 } else { 0.0 });
            if is_planted {
                planted_any = true;
                if leg < 8 {
                    flags |= 1 << (frame_flags::PLANTED_SHIFT + leg as u32);
                }
            }
        }
        row.extend(planted);
        debug_assert_eq!(row.len(), dims);
        let left = ((n - 1 - f) as f32) * dt;
        let one_shot = analysis.looping.is_none();
        if one_shot && left < config.end_zone {
            flags |= frame_flags::END_ZONE;
        } else if planted_any && !(one_shot && left < config.end_zone + config.entry_lead) {
            flags |= frame_flags::TRANSITION_ALLOWED;
        }
        out.flags[f] = flags;
        out.values.extend(row);
    }
    out
}

/// Per frame, the [`frame_flags::LATE_SWING_SHIFT`] bits: leg `i` (of the first 8) is in
/// the last third of a run of frames in the air (neither on its previous nor on its next
/// footstep). A looping clip's run across its seam is one run; a one-shot clip that starts
/// or ends in the air counts the run from its first or to its last frame.
fn late_swing_bits(analysis: &ClipAnalysis, legs: usize, n: usize) -> Vec<u32> {
    let mut bits = vec![0u32; n];
    let on_ground = |leg: usize, f: usize| {
        analysis.trajectories.sample(leg, f).flags
            & (stride_flags::PLANTED_PREV | stride_flags::PLANTED_NEXT)
            != 0
    };
    for leg in 0..legs.min(8) {
        let bit = 1 << (frame_flags::LATE_SWING_SHIFT + leg as u32);
        let mut runs: Vec<_> = runs_in_air(n, |f| on_ground(leg, f)).collect();
        let seam = analysis.looping.is_some()
            && runs.len() >= 2
            && runs[0].start == 0
            && runs[runs.len() - 1].end == n;
        if seam {
            // Across a looping clip's seam: its tail, then its head, as one run.
            let (head, tail) = (runs.remove(0), runs.pop().unwrap_or(n..n));
            let len = head.len() + tail.len();
            mark_last_third(&mut bits, bit, tail.chain(head), len);
        }
        for run in runs {
            let len = run.len();
            mark_last_third(&mut bits, bit, run, len);
        }
    }
    bits
}

/// Sets `bit` on the frames of a run of `len` frames in the air (in order) that lie in its
/// last third, by their middles.
fn mark_last_third(bits: &mut [u32], bit: u32, run: impl Iterator<Item = usize>, len: usize) {
    for (at, f) in run.enumerate() {
        if 6 * at + 3 >= 4 * len {
            bits[f] |= bit;
        }
    }
}

/// Per frame: root distance until the clip comes to a stop (the root stays below
/// `stop_speed` for `stop_hold` seconds, or until the clip's end), 0 when stopped, +∞ when
/// it never stops (looping clips never do).
fn stop_distances(
    clip: &ImportedClip,
    analysis: &ClipAnalysis,
    config: &FeatureConfig,
) -> Vec<f32> {
    let rm = &clip.root_motion;
    let n = rm.frames();
    if analysis.looping.is_some() {
        return vec![f32::INFINITY; n];
    }
    let speeds = rm.speeds();
    let hold = ((config.stop_hold * clip.clip.fps() as f32).round() as usize).max(1);
    // stopped_run[f]: how many frames from f on stay below the stop speed.
    let mut run = vec![0usize; n + 1];
    for f in (0..n).rev() {
        run[f] = if speeds[f] < config.stop_speed {
            run[f + 1] + 1
        } else {
            0
        };
    }
    let is_stop = |f: usize| run[f] >= hold || (run[f] > 0 && f + run[f] == n);
    let mut out = vec![f32::INFINITY; n];
    let mut next_stop: Option<usize> = None;
    for f in (0..n).rev() {
        if is_stop(f) {
            next_stop = Some(f);
        }
        if let Some(g) = next_stop {
            out[f] = (rm.distance[g] - rm.distance[f]).max(0.0);
        }
    }
    out
}
