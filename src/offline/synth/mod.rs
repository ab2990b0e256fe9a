//! Synthetic locomotion with exact ground truth: `footfall synth --out-dir data/synth`.
//!
//! A biped walks and runs at several speeds, starts, stops, turns by 45, 90 and 180 degrees,
//! turns on the spot with in-place steps, marches in place, strafes and walks backwards; a
//! quadruped walks and trots. Every foot is genuinely planted during stance: the heel pivots
//! at strike, the foot lies flat, then rolls over the fixed toe joint (paws stay put), so a
//! stride analysis has an exact truth to meet. Each clip is written as BVH (centimetres,
//! through footfall's writer) with a `<clip>.footsteps.json` listing every plant: foot,
//! frame range, position of the plant's reference point on the ground and yaw.
//!
//! Generation is deterministic: the same build writes the same bytes.

pub mod body;
pub mod gait;
pub mod truth;

use std::f32::consts::{FRAC_PI_2, PI};
use std::path::Path;

use crate::anim::{Clip, PoseColumns};
use crate::error::{Error, Result};
use body::{Body, Drive, Foot, FootPose, Plan, foot_pose};
use gait::{Gait, Key, Plant, RootPath, plan_plants};

/// Which body a clip animates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    /// The human.
    Biped,
    /// The dog.
    Quadruped,
}

/// Gait families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GaitKind {
    /// Human walk.
    Walk,
    /// Human run (flight phases).
    Run,
    /// Human sprint (short stance).
    Sprint,
    /// Dog walk (lateral sequence).
    DogWalk,
    /// Dog trot (diagonal pairs).
    DogTrot,
    /// Dog gallop (transverse: hind left, hind right, front left, front right; paws down
    /// for about three frames at 60 fps and rolling forward meanwhile, a flight between).
    DogGallop,
}

impl GaitKind {
    fn gait(self) -> Gait {
        let g = |period_at_rest, period_per_speed, duty, clearance| Gait {
            period_at_rest,
            period_per_speed,
            duty,
            clearance,
            slip: 0.0,
        };
        match self {
            GaitKind::Walk => g(1.25, -0.2, 0.6, 0.07),
            GaitKind::Run => g(0.78, -0.04, 0.36, 0.12),
            GaitKind::Sprint => g(0.7, -0.03, 0.28, 0.15),
            GaitKind::DogWalk => g(0.8, -0.06, 0.65, 0.06),
            GaitKind::DogTrot => g(0.56, -0.03, 0.45, 0.07),
            GaitKind::DogGallop => Gait {
                slip: 0.5,
                ..g(0.5, -0.03, 0.14, 0.08)
            },
        }
    }

    /// Phase offset of each leg, in the body's leg order.
    fn phases(self) -> &'static [f32] {
        match self {
            GaitKind::Walk | GaitKind::Run | GaitKind::Sprint => &[0.0, 0.5],
            // front_left, front_right, hind_left, hind_right
            GaitKind::DogWalk => &[0.25, 0.75, 0.0, 0.5],
            GaitKind::DogTrot => &[0.0, 0.5, 0.5, 0.0],
            GaitKind::DogGallop => &[0.5, 0.6, 0.0, 0.1],
        }
    }
}

/// What to generate for one clip.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ClipSpec {
    /// Clip name (file stem).
    pub name: String,
    /// One-line description.
    pub description: String,
    /// The body.
    pub body: BodyKind,
    /// The gait.
    pub gait: GaitKind,
    /// Frames per second.
    pub fps: f32,
    /// Duration, seconds.
    pub duration: f32,
    /// Control keys (speed, turn rate).
    #[serde(skip)]
    pub keys: Vec<Key>,
    /// Heading minus travel direction: 0 forward, π backwards, −π/2 strafing left.
    pub facing: f32,
    /// Keep stepping in place when the root stands still (no merging of plants).
    pub march: bool,
}

/// One plant in a ground-truth file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TruthPlant {
    /// First frame in contact.
    pub start_frame: usize,
    /// Last frame in contact.
    pub end_frame: usize,
    /// Contact begins before the clip's first frame.
    pub starts_before_clip: bool,
    /// Contact continues after the clip's last frame.
    pub ends_after_clip: bool,
    /// Strike and lift-off times, seconds (may lie outside the clip).
    pub strike_time: f32,
    /// Lift-off time.
    pub off_time: f32,
    /// Times at which the foot lies flat: from the end of the heel roll to heel-off
    /// (human feet; equal to strike and lift-off for paws). Before the flat phase the heel
    /// pivots, after it the toe joint does.
    pub flat_time: [f32; 2],
    /// The plant's reference point on the ground: the heel sole point (under the ankle)
    /// for human feet, the paw for dogs. Metres, world space.
    pub position: [f32; 3],
    /// Foot heading, radians (0 = +Z, positive toward +X).
    pub yaw: f32,
    /// How fast the reference point moves during the plant, m/s (a galloping paw rolls
    /// forward; zero for feet that stay put): it passes `position` mid-stance.
    #[serde(default)]
    pub slip: [f32; 3],
}

/// Ground truth for one foot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TruthFoot {
    /// Leg name, as rig detection names it.
    pub name: String,
    /// Plants in time order.
    pub plants: Vec<TruthPlant>,
}

/// Ground-truth footsteps of one clip.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Truth {
    /// Clip name.
    pub clip: String,
    /// Frames per second.
    pub fps: f32,
    /// Number of frames.
    pub frames: usize,
    /// What the plant reference point is.
    pub reference_point: String,
    /// Per foot.
    pub feet: Vec<TruthFoot>,
}

/// A generated clip and its truth.
#[derive(Debug, Clone)]
pub struct SynthClip {
    /// The clip, metres.
    pub clip: Clip,
    /// Its footsteps.
    pub truth: Truth,
    /// The spec it came from.
    pub spec: ClipSpec,
    /// Lowest pelvis height used (IK reachability).
    pub min_pelvis_height: f32,
    /// The root path the clip was driven along, per frame: ground position and heading.
    pub root_truth: Vec<(glam::Vec3, f32)>,
}

fn keys_constant(speed: f32, duration: f32) -> Vec<Key> {
    vec![
        Key {
            t: 0.0,
            speed,
            turn_rate: 0.0,
        },
        Key {
            t: duration,
            speed,
            turn_rate: 0.0,
        },
    ]
}

/// Walk straight, turn by `angle` between `t0` and `t1` (0.25 s ramps), walk on.
fn keys_turn(speed: f32, angle: f32, t0: f32, t1: f32, duration: f32) -> Vec<Key> {
    let ramp = 0.25;
    let rate = angle / (t1 - t0 - ramp);
    let k = |t, turn_rate| Key {
        t,
        speed,
        turn_rate,
    };
    vec![
        k(0.0, 0.0),
        k(t0, 0.0),
        k(t0 + ramp, rate),
        k(t1 - ramp, rate),
        k(t1, 0.0),
        k(duration, 0.0),
    ]
}

/// The standard synthetic set bundled in `data/synth`.
pub fn standard_set() -> Vec<ClipSpec> {
    let spec = |name: &str,
                description: &str,
                body,
                gait,
                fps,
                duration,
                keys: Vec<Key>,
                facing,
                march| ClipSpec {
        name: name.into(),
        description: description.into(),
        body,
        gait,
        fps,
        duration,
        keys,
        facing,
        march,
    };
    use BodyKind::*;
    use GaitKind::*;
    let k = |t, speed, turn_rate| Key {
        t,
        speed,
        turn_rate,
    };
    vec![
        spec(
            "walk_slow",
            "walk straight at 0.8 m/s",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_constant(0.8, 6.0),
            0.0,
            false,
        ),
        spec(
            "walk",
            "walk straight at 1.3 m/s",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_constant(1.3, 6.0),
            0.0,
            false,
        ),
        spec(
            "walk_fast",
            "walk straight at 1.6 m/s",
            Biped,
            Walk,
            60.0,
            5.0,
            keys_constant(1.6, 5.0),
            0.0,
            false,
        ),
        spec(
            "walk_30fps",
            "walk straight at 1.3 m/s, 30 fps",
            Biped,
            Walk,
            30.0,
            6.0,
            keys_constant(1.3, 6.0),
            0.0,
            false,
        ),
        spec(
            "jog",
            "run straight at 2.5 m/s",
            Biped,
            Run,
            60.0,
            4.0,
            keys_constant(2.5, 4.0),
            0.0,
            false,
        ),
        spec(
            "run",
            "run straight at 3.5 m/s",
            Biped,
            Run,
            60.0,
            4.0,
            keys_constant(3.5, 4.0),
            0.0,
            false,
        ),
        spec(
            "run_120fps",
            "run straight at 3.5 m/s, 120 fps",
            Biped,
            Run,
            120.0,
            3.0,
            keys_constant(3.5, 3.0),
            0.0,
            false,
        ),
        spec(
            "sprint",
            "sprint straight at 5 m/s",
            Biped,
            Sprint,
            60.0,
            3.0,
            keys_constant(5.0, 3.0),
            0.0,
            false,
        ),
        spec(
            "start_stop",
            "stand, start walking, walk at 1.3 m/s, stop, stand",
            Biped,
            Walk,
            60.0,
            8.0,
            vec![
                k(0.0, 0.0, 0.0),
                k(1.0, 0.0, 0.0),
                k(2.2, 1.3, 0.0),
                k(4.6, 1.3, 0.0),
                k(5.8, 0.0, 0.0),
                k(8.0, 0.0, 0.0),
            ],
            0.0,
            false,
        ),
        spec(
            "turn_left_45",
            "walk at 1.3 m/s with a 45 degree left turn",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_turn(1.3, PI / 4.0, 2.0, 3.5, 6.0),
            0.0,
            false,
        ),
        spec(
            "turn_right_90",
            "walk at 1.3 m/s with a 90 degree right turn",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_turn(1.3, -FRAC_PI_2, 2.0, 4.0, 6.0),
            0.0,
            false,
        ),
        spec(
            "turn_left_180",
            "walk at 1.2 m/s with a 180 degree left U-turn",
            Biped,
            Walk,
            60.0,
            8.0,
            keys_turn(1.2, PI, 2.0, 5.0, 8.0),
            0.0,
            false,
        ),
        spec(
            "turn_on_spot_90",
            "stand, turn 90 degrees left on the spot with in-place steps, stand",
            Biped,
            Walk,
            60.0,
            5.0,
            keys_turn(0.0, FRAC_PI_2, 1.0, 3.5, 5.0),
            0.0,
            false,
        ),
        spec(
            "turn_on_spot_180",
            "stand, turn 180 degrees right on the spot with in-place steps, stand",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_turn(0.0, -PI, 1.0, 4.5, 6.0),
            0.0,
            false,
        ),
        spec(
            "step_in_place",
            "march in place without moving (stationary strides)",
            Biped,
            Walk,
            60.0,
            5.0,
            keys_constant(0.0, 5.0),
            0.0,
            true,
        ),
        spec(
            "strafe_left",
            "face ahead, sidestep left at 0.7 m/s",
            Biped,
            Walk,
            60.0,
            5.0,
            keys_constant(0.7, 5.0),
            -FRAC_PI_2,
            false,
        ),
        spec(
            "strafe_right",
            "face ahead, sidestep right at 0.7 m/s",
            Biped,
            Walk,
            60.0,
            5.0,
            keys_constant(0.7, 5.0),
            FRAC_PI_2,
            false,
        ),
        spec(
            "walk_backward",
            "walk backwards at 0.9 m/s",
            Biped,
            Walk,
            60.0,
            6.0,
            keys_constant(0.9, 6.0),
            PI,
            false,
        ),
        spec(
            "dog_walk",
            "dog walks at 0.8 m/s with a 60 degree left turn",
            Quadruped,
            DogWalk,
            60.0,
            6.0,
            keys_turn(0.8, PI / 3.0, 2.5, 4.0, 6.0),
            0.0,
            false,
        ),
        spec(
            "dog_trot",
            "dog trots straight at 1.8 m/s",
            Quadruped,
            DogTrot,
            60.0,
            5.0,
            keys_constant(1.8, 5.0),
            0.0,
            false,
        ),
        spec(
            "dog_gallop",
            "dog gallops straight at 4 m/s: paws down about three frames, rolling at 0.5 m/s",
            Quadruped,
            DogGallop,
            60.0,
            4.0,
            keys_constant(4.0, 4.0),
            0.0,
            false,
        ),
    ]
}

fn make_body(spec: &ClipSpec) -> Body {
    match spec.body {
        BodyKind::Biped => {
            let mut b = body::biped();
            match spec.gait {
                GaitKind::Walk => body::set_roll(&mut b, 0.26, 0.61, 0.15, 0.55),
                _ => body::set_roll(&mut b, 0.1, 0.52, 0.1, 0.45),
            }
            b
        }
        BodyKind::Quadruped => body::quadruped(),
    }
}

/// Generates one clip.
pub fn generate(spec: &ClipSpec) -> Result<SynthClip> {
    let body = make_body(spec);
    let gait = spec.gait.gait();
    let phases = spec.gait.phases();
    if phases.len() != body.legs.len() {
        return Err(Error::InvalidArgument(format!(
            "{}: gait {:?} does not fit the body",
            spec.name, spec.gait
        )));
    }
    let path = RootPath::integrate(
        &spec.keys,
        &gait,
        spec.facing,
        0.0,
        -4.0,
        spec.duration + 4.0,
    );
    let plants: Vec<Vec<Plant>> = body
        .legs
        .iter()
        .zip(phases)
        .map(|(leg, &ph)| plan_plants(&path, &gait, leg.nominal, ph, !spec.march))
        .collect();
    let frames = (spec.duration * spec.fps).round() as usize;
    let fps = spec.fps;
    let time = |f: usize| f as f32 / fps;
    let drive = |t: f32, h: f32| Drive {
        root: path.position(t),
        heading: path.heading(t),
        speed: path.speed(t),
        phase: path.phase(t),
        pelvis_height: h,
    };
    let feet_at = |t: f32| -> Vec<FootPose> {
        body.legs
            .iter()
            .zip(&plants)
            .map(|(leg, p)| foot_pose(leg, p, &gait, t))
            .collect()
    };
    let amount = |t: f32| path.speed(t).abs().min(2.5) / 2.5;
    let nominal = |t: f32| {
        let bob = match body.plan {
            Plan::Biped => 0.012 * (2.0 * std::f32::consts::TAU * path.phase(t)).cos(),
            Plan::Quadruped => 0.0,
        };
        body.pelvis_height - 0.03 * amount(t) + bob
    };

    // Pass 1: the highest pelvis each frame at which every leg reaches its target.
    let mut allowed = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = time(f);
        let h = nominal(t);
        let posed = body.pose(drive(t, h), &feet_at(t));
        let mut drop = 0.0f32;
        for (li, &(hip, target, _, _)) in posed.legs.iter().enumerate() {
            let leg = &body.legs[li];
            let l = 0.995
                * (body.skeleton.joints[leg.knee].offset.length()
                    + body.skeleton.joints[leg.ankle].offset.length());
            let d = target - hip;
            let r = (d.x * d.x + d.z * d.z).sqrt();
            if r >= l {
                return Err(Error::InvalidArgument(format!(
                    "{}: leg {} cannot reach its target at t = {t:.3} s (horizontal {r:.3} m, leg {l:.3} m)",
                    spec.name, leg.name
                )));
            }
            let max_dy = (l * l - r * r).sqrt();
            drop = drop.max((hip.y - target.y) - max_dy);
        }
        allowed.push(h - drop.max(0.0));
    }
    // Erode then box-filter with the same radius: smooth and never above `allowed`.
    let w = ((0.12 * fps).round() as usize).max(1);
    let eroded: Vec<f32> = (0..frames)
        .map(|f| {
            allowed[f.saturating_sub(w)..(f + w + 1).min(frames)]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    let heights: Vec<f32> = (0..frames)
        .map(|f| {
            let s = &eroded[f.saturating_sub(w)..(f + w + 1).min(frames)];
            s.iter().sum::<f32>() / s.len() as f32
        })
        .collect();

    // Pass 2: pose.
    let skel = body.skeleton.clone();
    let mut local = PoseColumns::identity(skel.joint_count(), frames);
    for f in 0..frames {
        let t = time(f);
        let posed = body.pose(drive(t, heights[f].min(allowed[f])), &feet_at(t));
        for (li, &(_, _, reached, _)) in posed.legs.iter().enumerate() {
            if !reached {
                return Err(Error::InvalidArgument(format!(
                    "{}: leg {} out of reach at frame {f}",
                    spec.name, body.legs[li].name
                )));
            }
        }
        for (j, joint) in skel.joints.iter().enumerate() {
            let t = if joint.parent.is_none() {
                posed.root
            } else {
                joint.offset
            };
            local.set(j, f, posed.local[j], t);
        }
    }
    let min_pelvis_height = heights.iter().copied().fold(f32::INFINITY, f32::min);

    let truth = Truth {
        clip: spec.name.clone(),
        fps,
        frames,
        reference_point: match body.plan {
            Plan::Biped => "heel sole point: on the ground under the ankle".into(),
            Plan::Quadruped => "paw: the end site of the hand or foot bone".into(),
        },
        feet: body
            .legs
            .iter()
            .zip(&plants)
            .map(|(leg, ps)| TruthFoot {
                name: leg.name.to_string(),
                plants: ps
                    .iter()
                    .filter_map(|p| truth_plant(leg.foot, p, fps, frames))
                    .collect(),
            })
            .collect(),
    };
    Ok(SynthClip {
        clip: Clip {
            name: spec.name.clone(),
            skeleton: skel,
            frame_time: 1.0 / fps as f64,
            local,
        },
        truth,
        spec: spec.clone(),
        min_pelvis_height,
        root_truth: (0..frames)
            .map(|f| (path.position(time(f)), path.heading(time(f))))
            .collect(),
    })
}

fn truth_plant(foot: Foot, p: &Plant, fps: f32, frames: usize) -> Option<TruthPlant> {
    if frames == 0 {
        return None;
    }
    let last = frames as f32 - 1.0;
    let first_frame = (p.strike * fps).ceil().max(0.0);
    let last_frame = (p.off * fps).floor().min(last);
    if first_frame > last_frame {
        return None;
    }
    let flat_time = match foot {
        Foot::Plantigrade {
            heel_rock,
            heel_off,
            ..
        } => {
            let d = p.off - p.strike;
            [p.strike + heel_rock * d, p.strike + heel_off * d]
        }
        Foot::Digitigrade { .. } => [p.strike, p.off],
    };
    Some(TruthPlant {
        start_frame: first_frame as usize,
        end_frame: last_frame as usize,
        starts_before_clip: p.strike < 0.0,
        ends_after_clip: p.off > last / fps,
        strike_time: p.strike,
        off_time: p.off,
        flat_time,
        position: p.position.to_array(),
        yaw: crate::anim::rotation::wrap_angle(p.yaw),
        slip: p.slip.to_array(),
    })
}

/// Metres per unit of the bundled BVH files (they are written in centimetres).
pub const BUNDLED_SCALE: f32 = 0.01;

/// Summary of one written clip.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WrittenClip {
    /// Clip name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Body.
    pub body: BodyKind,
    /// Gait.
    pub gait: GaitKind,
    /// Frames.
    pub frames: usize,
    /// Frames per second.
    pub fps: f32,
    /// Number of plants in the truth file.
    pub plants: usize,
    /// Lowest pelvis height, metres.
    pub min_pelvis_height: f32,
}

/// Generates the standard set into `dir`: `<clip>.bvh`, `<clip>.footsteps.json` and an
/// index `synth.json`.
pub fn write_standard_set(dir: &Path) -> Result<Vec<WrittenClip>> {
    use rayon::prelude::*;
    let specs = standard_set();
    let clips: Vec<SynthClip> = specs.par_iter().map(generate).collect::<Result<_>>()?;
    let mut written = Vec::new();
    for c in &clips {
        let bvh = dir.join(format!("{}.bvh", c.spec.name));
        crate::offline::bvh::write_bvh_file(&c.clip, BUNDLED_SCALE, &bvh)?;
        let json = crate::error::to_json_pretty(&c.truth)?;
        crate::offline::write_atomically(
            &dir.join(format!("{}.footsteps.json", c.spec.name)),
            json.as_bytes(),
        )?;
        written.push(WrittenClip {
            name: c.spec.name.clone(),
            description: c.spec.description.clone(),
            body: c.spec.body,
            gait: c.spec.gait,
            frames: c.truth.frames,
            fps: c.truth.fps,
            plants: c.truth.feet.iter().map(|f| f.plants.len()).sum(),
            min_pelvis_height: c.min_pelvis_height,
        });
    }
    let index = crate::error::to_json_pretty(&written)?;
    crate::offline::write_atomically(&dir.join("synth.json"), index.as_bytes())?;
    Ok(written)
}
