//! Simulating scenarios offline: run a crowd over a scenario, record what it did, measure it
//! and write it out (`footfall simulate`).
//!
//! Metrics (per character and over all characters):
//! * **foot skate**: per foot and frame, the horizontal footbase displacement weighted by
//!   `2 − 2^(h/H)` where its height above the ground `h < H = 3.3 cm` (0 above), averaged
//!   over every foot-frame, in mm per frame;
//! * **footstep prediction**: the distance between where a foot was predicted to land when
//!   it lifted off and where it landed;
//! * **path tracking**: the horizontal distance of the root from the path (RMS and max);
//! * **stop accuracy**: for characters told to stop, the root's and the feet's (their
//!   midpoint's) horizontal distance from the path's end at the end, and the feet's
//!   largest speed over the last quarter second (at rest: 0);
//! * **trajectory error**: how far (mean, metres, at the schema's distance samples) the
//!   chosen frames' future root positions lie from the path's — the measure that compares
//!   distance-sampled and time-sampled queries.

pub mod export;
pub mod meter;
pub mod plots;
pub mod posed;
pub mod scenario;
pub mod viewer;

use std::io::Write;
use std::path::Path as FsPath;
use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use serde::Serialize;

use crate::db::Database;
use crate::error::{Error, Result};
use crate::runtime::ground::Ground;
use crate::runtime::locomotion::{Crowd, LocomotionData, Settings};
use crate::search::Budget;

pub use scenario::Scenario;

/// Height below which a foot counts for skating, metres.
pub const SKATE_HEIGHT: f32 = 0.033;

/// A footstep a character landed.
#[derive(Debug, Clone, Copy)]
pub struct LandedStep {
    /// The character's index.
    pub character: usize,
    /// The foot (leg index).
    pub foot: usize,
    /// The frame it landed in.
    pub frame: usize,
    /// The footstep it landed on.
    pub landed: Vec3,
    /// Where the posed foot was in that frame (its footbase after IK): the footstep unless
    /// the leg fell short of it.
    pub posed: Vec3,
    /// Where it was predicted to land at lift-off (NaN: no prediction).
    pub predicted: Vec3,
    /// A transition interrupted its swing.
    pub interrupted: bool,
}

/// What a run produced. The per-frame vectors (`root`, `feet`, `targets`, `played`,
/// `soles`, `joints`, and `searches` when recorded) are filled only when [`Output::keep`]
/// asks for them (the viewer draws them); the figures are metered as the run goes
/// ([`Recording::meters`]) and the CSV files written as it goes, so memory stays flat
/// however long the run.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Time step.
    pub dt: f32,
    /// Legs per character.
    pub legs: usize,
    /// Character names.
    pub names: Vec<String>,
    /// Per frame and character: root x, y, z, yaw.
    pub root: Vec<[f32; 4]>,
    /// Per frame, character and foot: footbase x, y, z, yaw, planted (0/1), ground height
    /// under it.
    pub feet: Vec<[f32; 6]>,
    /// Per frame, character and foot: IK target x, y, z and predicted next footstep x, y, z.
    pub targets: Vec<[f32; 6]>,
    /// Every footstep landed, in the order they landed.
    pub footsteps: Vec<LandedStep>,
    /// Per frame and character: the database frame played.
    pub played: Vec<u32>,
    /// Clip names, indexed by the database's clip index, and each clip's first frame.
    pub clips: Vec<(String, u32)>,
    /// Per frame, character and foot: the heel and toe sole points of the posed foot.
    pub soles: Vec<[Vec3; 2]>,
    /// Per frame and character: skeleton index and world joint positions after IK.
    pub joints: Vec<(usize, Vec<Vec3>)>,
    /// Per frame and character, with [`Output::export`]: skeleton index and the local pose
    /// after IK (rotations, translations), the root joint's in the world.
    pub poses: Vec<(usize, Vec<glam::Quat>, Vec<Vec3>)>,
    /// Every search as recorded with [`Output::debug`] (or `Settings::debug`), in the order
    /// they ran: the frame it ran in (whose `root` is the character's frame the trajectories
    /// are in), the character's index and the record. Filled only when [`Output::keep`]
    /// asks for the frames too (the viewer shows them).
    pub searches: Vec<(
        usize,
        usize,
        crate::runtime::locomotion::debug::SearchRecord,
    )>,
    /// Leg names, in leg order.
    pub leg_names: Vec<String>,
    /// Per character: the figures metered as the run went (empty for a recording made
    /// otherwise: its frames are measured instead).
    pub meters: Vec<meter::CharacterMeter>,
    /// Skeleton parents (for drawing), per skeleton.
    pub parents: Vec<Vec<i32>>,
    /// Per skeleton: the rest length of every joint's bone (to its parent), or NaN where
    /// the bone's translation is animated (its length is the clip's).
    pub rest_lengths: Vec<Vec<f32>>,
    /// Per skeleton and leg: the ankle and toe joints (the ankle twice without a toe).
    pub foot_joints: Vec<Vec<[usize; 2]>>,
    /// Per character: the frames in which it started a transition.
    pub transition_frames: Vec<Vec<usize>>,
    /// Per character: corrective steps (planted feet out of reach that stepped).
    pub corrective_steps: Vec<usize>,
    /// Per character: swings a transition cut short (the foot put down where it was).
    pub cut_swings: Vec<usize>,
    /// Acceleration spikes ("pops", see [`POP_ACCELERATION`]) per second of the database
    /// clips the characters played, over all joints.
    pub source_pops_per_second: f64,
    /// Seconds per update.
    pub frame_seconds: Vec<f64>,
    /// Searches deferred, over the run.
    pub deferred: u64,
    /// Searches requested, over the run.
    pub requests: u64,
    /// The longest a request waited, frames.
    pub longest_wait: u32,
    /// The database clips the characters played (sorted).
    pub played_clips: Vec<usize>,
    /// The paths' points (ground plane).
    pub paths: Vec<Vec<Vec3>>,
    /// Mean trajectory error and searches per character.
    pub trajectory_error: Vec<(f64, u32)>,
    /// Transitions per character.
    pub transitions: usize,
    /// Searches with no frame passing the filter.
    pub no_match: usize,
    /// Whether each character arrived (stop at end).
    pub arrived: Vec<bool>,
    /// Frames simulated.
    pub frames: usize,
}

/// Joint acceleration that counts as a pop, m/s²: a second difference of 3 cm at 60 Hz.
pub const POP_ACCELERATION: f32 = 0.03 * 3600.0;

/// How far a point may be from the ground and still count as on it (contact) or above it
/// (penetration), metres.
pub const CONTACT_TOLERANCE: f32 = 0.01;

/// Pops per second of the database clips `clips`, played at the simulation's rate: world
/// joint positions of every frame, resampled to steps of `dt` by linear interpolation (as
/// the runtime plays them), counted like the simulation's (joint-frames whose acceleration
/// by second differences exceeds [`POP_ACCELERATION`]).
pub fn source_pops_per_second(db: &Database, dt: f32, clips: &[usize]) -> f64 {
    if !dt.is_finite() || dt <= 0.0 {
        return 0.0;
    }
    let schema = db.schema();
    let (mut pops, mut seconds) = (0u64, 0.0f64);
    let (mut rot, mut pos, mut model_rot) = (Vec::new(), Vec::new(), Vec::new());
    for &clip in clips {
        let Some(c) = db.clips().get(clip) else {
            continue;
        };
        let parents: Vec<Option<usize>> = schema.skeletons[c.skeleton.get() as usize]
            .joints
            .iter()
            .map(|j| j.parent)
            .collect();
        let joints = parents.len();
        let order: Vec<usize> = (0..joints).collect();
        let frames = c.frames.get() as usize;
        let fps = c.fps.get();
        if frames < 3 || !fps.is_finite() || fps <= 0.0 {
            continue;
        }
        rot.resize(joints, glam::Quat::IDENTITY);
        pos.resize(joints, Vec3::ZERO);
        model_rot.resize(joints, glam::Quat::IDENTITY);
        let mut world = vec![Vec3::ZERO; joints * frames];
        for f in 0..frames {
            if db.pose(clip, f, &mut rot, &mut pos).is_ok() {
                let w = &mut world[f * joints..(f + 1) * joints];
                crate::anim::fk::pose_to_model(&parents, &order, &rot, &pos, &mut model_rot, w);
            }
        }
        let at = |t: f32, j: usize| {
            let i = (t.floor() as usize).min(frames - 1);
            let k = (i + 1).min(frames - 1);
            let u = t - i as f32;
            world[i * joints + j].lerp(world[k * joints + j], u)
        };
        let step = dt * fps;
        let steps = ((frames - 1) as f32 / step).floor() as usize;
        let limit = POP_ACCELERATION * dt * dt;
        for s in 1..steps {
            let t = s as f32 * step;
            for j in 0..joints {
                let a = at(t + step, j) - 2.0 * at(t, j) + at(t - step, j);
                pops += u64::from(a.length() > limit);
            }
        }
        seconds += steps.saturating_sub(1) as f64 * dt as f64;
    }
    if seconds > 0.0 {
        pops as f64 / seconds
    } else {
        0.0
    }
}

/// Where a run's CSV files go and what it keeps in memory.
#[derive(Debug, Clone, Copy, Default)]
pub struct Output<'a> {
    /// The folder `root.csv`, `feet.csv`, `footsteps.csv` (and `joints.csv`) are written
    /// into as the run goes (`None`: no files).
    pub dir: Option<&'a FsPath>,
    /// Also write `joints.csv` (world joint positions after IK).
    pub joints: bool,
    /// Keep every frame in the [`Recording`] (for the viewer; memory grows with the run).
    pub keep: bool,
    /// Record every search: write `searches.csv` (see [`write_search_row`]) and, with
    /// `keep`, keep them in the [`Recording`] for the viewer.
    pub debug: bool,
    /// Keep every character's local pose after IK in the [`Recording`] (`poses`), for
    /// [`export::write_animations`].
    pub export: bool,
}

/// The CSV files a run writes as it goes.
struct CsvFiles {
    dir: std::path::PathBuf,
    root: std::io::BufWriter<std::fs::File>,
    feet: std::io::BufWriter<std::fs::File>,
    footsteps: std::io::BufWriter<std::fs::File>,
    joints: Option<std::io::BufWriter<std::fs::File>>,
    searches: Option<std::io::BufWriter<std::fs::File>>,
}

impl CsvFiles {
    fn create(
        dir: &FsPath,
        joints: bool,
        debug: Option<&[crate::db::schema::FeatureGroup]>,
    ) -> Result<CsvFiles> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        for (name, written) in [("joints.csv", joints), ("searches.csv", debug.is_some())] {
            let stale = dir.join(name);
            if !written && std::fs::metadata(&stale).is_ok_and(|m| m.is_file()) {
                // An earlier run's files must not pass for this run's.
                std::fs::remove_file(&stale).map_err(|e| Error::io(&stale, e))?;
            }
        }
        let mut files = CsvFiles {
            dir: dir.to_path_buf(),
            root: create(dir, "root.csv")?,
            feet: create(dir, "feet.csv")?,
            footsteps: create(dir, "footsteps.csv")?,
            joints: if joints {
                Some(create(dir, "joints.csv")?)
            } else {
                None
            },
            searches: match debug {
                Some(_) => Some(create(dir, "searches.csv")?),
                None => None,
            },
        };
        if let (Some(w), Some(groups)) = (files.searches.as_mut(), debug) {
            let mut header = String::from(
                "frame,time,character,playing_clip,playing_frame,forced,waited,relaxed,outcome,chosen_clip,chosen_frame,cost,continue_cost,exact",
            );
            for g in groups {
                header.push_str(&format!(",{0}_chosen,{0}_playing", g.name));
            }
            header.push_str(",candidates,filter,query");
            writeln!(w, "{header}").map_err(|e| Error::io(dir.join("searches.csv"), e))?;
        }
        let e = files.io("root.csv");
        writeln!(files.root, "frame,time,character,x,y,z,yaw,clip,clip_frame").map_err(e)?;
        let e = files.io("feet.csv");
        writeln!(
            files.feet,
            "frame,time,character,foot,x,y,z,yaw,planted,heel_x,heel_y,heel_z,toe_x,toe_y,toe_z"
        )
        .map_err(e)?;
        let e = files.io("footsteps.csv");
        writeln!(
            files.footsteps,
            "character,foot,frame,x,y,z,predicted_x,predicted_y,predicted_z,posed_x,posed_y,posed_z"
        )
        .map_err(e)?;
        if let Some(w) = files.joints.as_mut() {
            writeln!(w, "frame,time,character,joint,x,y,z")
                .map_err(|e| Error::io(dir.join("joints.csv"), e))?;
        }
        Ok(files)
    }

    fn io(&self, name: &str) -> impl Fn(std::io::Error) -> Error + use<> {
        let p = self.dir.join(name);
        move |e| Error::io(&p, e)
    }

    fn finish(mut self) -> Result<()> {
        self.root.flush().map_err(self.io("root.csv"))?;
        self.feet.flush().map_err(self.io("feet.csv"))?;
        self.footsteps.flush().map_err(self.io("footsteps.csv"))?;
        if let Some(mut w) = self.joints.take() {
            w.flush().map_err(self.io("joints.csv"))?;
        }
        if let Some(mut w) = self.searches.take() {
            w.flush().map_err(self.io("searches.csv"))?;
        }
        Ok(())
    }
}

/// Runs `scenario` on `db`, metering every character as it goes, writing the CSV files
/// `output` asks for as it goes and keeping the frames it asks to keep.
pub fn run(
    db: &Arc<Database>,
    scenario: &Scenario,
    settings: &Settings,
    threads: usize,
    output: &Output,
    budget: Budget,
) -> Result<(Recording, Box<dyn Ground>)> {
    scenario.validate().map_err(Error::InvalidArgument)?;
    let ground = scenario.build_ground();
    let lib = LocomotionData::new(Arc::clone(db))?;
    let legs = lib.legs();
    let mut settings = settings.clone();
    settings.joints = true;
    settings.debug |= output.debug;
    let goals = scenario.goals()?;
    let skeletons = &db.schema().skeletons;
    let mut crowd = Crowd::new(lib, settings, threads, goals.len())?;
    let mut rec = Recording {
        dt: scenario.dt,
        legs,
        leg_names: db.schema().legs.clone(),
        names: scenario
            .characters
            .iter()
            .enumerate()
            .map(|(i, c)| {
                if c.name.is_empty() {
                    format!("c{i}")
                } else {
                    c.name.clone()
                }
            })
            .collect(),
        paths: goals.iter().map(|g| g.path.points().to_vec()).collect(),
        parents: skeletons
            .iter()
            .map(|s| {
                s.joints
                    .iter()
                    .map(|j| j.parent.map_or(-1, |p| p as i32))
                    .collect()
            })
            .collect(),
        rest_lengths: skeletons
            .iter()
            .map(|s| {
                s.joints
                    .iter()
                    .map(|j| {
                        if j.parent.is_none() || j.translated {
                            f32::NAN
                        } else {
                            Vec3::from_array(j.offset).length()
                        }
                    })
                    .collect()
            })
            .collect(),
        foot_joints: skeletons
            .iter()
            .map(|s| {
                s.legs
                    .iter()
                    .map(|l| [l.chain[2], l.toe.unwrap_or(l.chain[2])])
                    .collect()
            })
            .collect(),
        transition_frames: vec![Vec::new(); goals.len()],
        corrective_steps: vec![0; goals.len()],
        cut_swings: vec![0; goals.len()],
        clips: db
            .clips()
            .iter()
            .map(|c| {
                (
                    db.schema()
                        .clip_names
                        .get(c.name.get() as usize)
                        .cloned()
                        .unwrap_or_default(),
                    c.first_frame.get(),
                )
            })
            .collect(),
        ..Recording::default()
    };
    rec.meters = vec![meter::CharacterMeter::default(); goals.len()];
    let mut files = match output.dir {
        Some(dir) => Some(CsvFiles::create(
            dir,
            output.joints,
            crowd.settings().debug.then_some(&db.schema().groups[..]),
        )?),
        None => None,
    };
    let keep = output.keep;
    let (mut feet_now, mut soles_now) = (Vec::new(), Vec::new());
    let max_joints = crowd.data().max_joints();
    let (mut pose_rot, mut pose_pos) = (
        vec![glam::Quat::IDENTITY; max_joints],
        vec![Vec3::ZERO; max_joints],
    );
    let mut played = std::collections::BTreeSet::new();
    let mut last_played = vec![u32::MAX; goals.len()];
    // What the joint meters read of the recording (skeleton parents, rest lengths, foot
    // joints), apart from the frames it collects.
    let statics = Recording {
        dt: rec.dt,
        parents: rec.parents.clone(),
        rest_lengths: rec.rest_lengths.clone(),
        foot_joints: rec.foot_joints.clone(),
        ..Recording::default()
    };
    // Characters with pauses walk their schedule stretch by stretch.
    let schedules = scenario.schedules()?;
    let mut ids = Vec::with_capacity(schedules.len());
    for s in &schedules {
        ids.push(crowd.spawn(s.legs[0].clone())?);
    }
    // Per character: the stretch walked and, once arrived, how long it has stood.
    let mut stretch = vec![0usize; schedules.len()];
    let mut stood = vec![0.0f32; schedules.len()];
    let frames = scenario.frames();
    for frame in 0..frames {
        let t0 = Instant::now();
        let stats = crowd.update(scenario.dt, ground.as_ref(), budget);
        for (i, s) in schedules.iter().enumerate() {
            let k = stretch[i];
            if k + 1 < s.legs.len() && crowd.arrived(ids[i]) == Some(true) {
                stood[i] += scenario.dt;
                if stood[i] >= s.waits[k] {
                    stretch[i] = k + 1;
                    stood[i] = 0.0;
                    crowd.set_goal(ids[i], s.legs[k + 1].clone())?;
                }
            }
        }
        rec.frame_seconds.push(t0.elapsed().as_secs_f64());
        rec.deferred += stats.deferred as u64;
        rec.requests += stats.requests as u64;
        rec.longest_wait = rec.longest_wait.max(stats.longest_wait);
        rec.transitions += stats.transitions;
        rec.no_match += stats.no_match;
        let time = frame as f32 * scenario.dt;
        for (i, &id) in ids.iter().enumerate() {
            // (No character of a scenario is ever removed: every id answers.)
            let (Some(p), Some(yaw), Some(g), Some(skeleton), Some(joints), Some(feet)) = (
                crowd.position(id),
                crowd.yaw(id),
                crowd.frame(id),
                crowd.skeleton(id),
                crowd.joints(id),
                crowd.feet(id),
            ) else {
                continue;
            };
            let root = [p.x, p.y, p.z, yaw];
            if g != last_played[i] {
                last_played[i] = g;
                if let Some((clip, _)) = db.clip_of_frame(g as usize) {
                    played.insert(clip);
                }
            }
            feet_now.clear();
            soles_now.clear();
            for f in feet {
                let fb = f.footbase;
                let h = ground
                    .ground_under(fb.position.x, fb.position.z, fb.position.y)
                    .map_or(0.0, |h| h.height);
                feet_now.push([
                    fb.position.x,
                    fb.position.y,
                    fb.position.z,
                    fb.yaw,
                    f32::from(u8::from(f.planted)),
                    h,
                ]);
                soles_now.push(f.soles);
                if keep {
                    let (t, n) = (f.target.position, f.next.position);
                    rec.targets.push([t.x, t.y, t.z, n.x, n.y, n.z]);
                }
            }
            rec.meters[i].frame(
                &statics,
                ground.as_ref(),
                &goals[i].path,
                frames,
                meter::CharacterFrame {
                    root,
                    feet: &feet_now,
                    soles: &soles_now,
                    joints: Some((skeleton, joints)),
                },
            );
            if let Some(w) = files.as_mut() {
                write_rows(
                    w, &rec, frame, time, i, root, g, &feet_now, &soles_now, joints,
                )?;
            }
            if output.export {
                let n = crowd.local_pose(id, &mut pose_rot, &mut pose_pos)?;
                // The root joint relative to the character: into the world.
                let turn = crate::anim::rotation::yaw_quat(yaw);
                for j in 0..n {
                    if skeletons[skeleton].joints[j].parent.is_none() {
                        pose_rot[j] = turn * pose_rot[j];
                        pose_pos[j] = p + turn * pose_pos[j];
                    }
                }
                rec.poses
                    .push((skeleton, pose_rot[..n].to_vec(), pose_pos[..n].to_vec()));
            }
            if keep {
                rec.root.push(root);
                rec.played.push(g);
                rec.feet.extend_from_slice(&feet_now);
                rec.soles.extend_from_slice(&soles_now);
                rec.joints.push((skeleton, joints.to_vec()));
            }
            let t = crowd.transitions(id).unwrap_or(0) as usize;
            let list = &mut rec.transition_frames[i];
            while list.len() < t {
                list.push(frame);
            }
        }
        if keep && crowd.settings().debug {
            for r in crowd.searches() {
                let c = crowd
                    .index_of(crate::runtime::locomotion::CharacterId(r.character))
                    .unwrap_or(r.character as usize);
                rec.searches.push((frame, c, r.clone()));
            }
        }
        if let Some(w) = files.as_mut().and_then(|f| f.searches.as_mut()) {
            for r in crowd.searches() {
                write_search_row(w, db, frame, time, r).map_err(|e| {
                    Error::io(
                        output.dir.unwrap_or(FsPath::new(".")).join("searches.csv"),
                        e,
                    )
                })?;
            }
        }
        for e in crowd.events() {
            let c = crowd.index_of(e.character).unwrap_or(0);
            if e.corrective {
                rec.corrective_steps[c] += 1;
            }
            if e.interrupted && e.predicted.is_none() {
                rec.cut_swings[c] += 1;
            }
            let posed = crowd
                .feet(e.character)
                .and_then(|mut f| f.nth(e.foot as usize))
                .map_or(e.landed, |f| f.footbase.position);
            let step = LandedStep {
                character: c,
                foot: e.foot as usize,
                frame,
                landed: e.landed,
                posed,
                predicted: e.predicted.unwrap_or(Vec3::NAN),
                interrupted: e.interrupted,
            };
            if let Some(w) = files.as_mut() {
                write_footstep(w, &rec.names, &step)?;
            }
            rec.footsteps.push(step);
        }
    }
    rec.frames = frames;
    rec.trajectory_error = ids
        .iter()
        .map(|&id| crowd.trajectory_error(id).unwrap_or((0.0, 0)))
        .collect();
    rec.arrived = ids
        .iter()
        .map(|&id| crowd.arrived(id) == Some(true))
        .collect();
    rec.played_clips = played.into_iter().collect();
    rec.source_pops_per_second = source_pops_per_second(db, scenario.dt, &rec.played_clips);
    if let Some(f) = files {
        f.finish()?;
    }
    Ok((rec, ground))
}

/// One character's rows of one frame in `root.csv`, `feet.csv` and `joints.csv`.
#[allow(clippy::too_many_arguments)]
fn write_rows(
    w: &mut CsvFiles,
    rec: &Recording,
    f: usize,
    time: f32,
    c: usize,
    r: [f32; 4],
    played: u32,
    feet: &[[f32; 6]],
    soles: &[[Vec3; 2]],
    joints: &[Vec3],
) -> Result<()> {
    let name = &rec.names[c];
    let k = rec
        .clips
        .partition_point(|c| c.1 <= played)
        .saturating_sub(1);
    let (clip, first) = rec.clips.get(k).map_or(("", 0), |c| (c.0.as_str(), c.1));
    writeln!(
        w.root,
        "{f},{time:.5},{name},{:.5},{:.5},{:.5},{:.5},{clip},{}",
        r[0],
        r[1],
        r[2],
        r[3],
        played.saturating_sub(first)
    )
    .map_err(w.io("root.csv"))?;
    for (k, (v, [h, t])) in feet.iter().zip(soles).enumerate() {
        writeln!(
            w.feet,
            "{f},{time:.5},{name},{k},{:.5},{:.5},{:.5},{:.5},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}",
            v[0], v[1], v[2], v[3], v[4] as u8, h.x, h.y, h.z, t.x, t.y, t.z
        )
        .map_err(w.io("feet.csv"))?;
    }
    if let Some(out) = w.joints.as_mut() {
        let p = w.dir.join("joints.csv");
        for (j, p3) in joints.iter().enumerate() {
            writeln!(
                out,
                "{f},{time:.5},{name},{j},{:.5},{:.5},{:.5}",
                p3.x, p3.y, p3.z
            )
            .map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

/// One search's row in `searches.csv` (written with `simulate --debug`): the frame and time
/// it ran, the character, the clip and clip frame it was playing, whether it was forced and
/// how many frames it had waited, its outcome (`first`, `transition`, `same_frame`,
/// `continuing_cheaper`, `nothing_cheaper`, `no_match`, `deferred`, `invalid_query`), the
/// chosen clip and frame (empty if none), the chosen cost and the cost of continuing (`inf`
/// when continuing was not allowed), whether it ran to the end, then per feature group the
/// chosen frame's cost and the playing frame's, then the runners-up of a reference scan as
/// `clip:frame:cost` separated by `;`, the filter in words, and the query's features (as
/// stored: normalised and weighted, the space of `export-features`) separated by `;`.
pub fn write_search_row(
    w: &mut impl Write,
    db: &Database,
    frame: usize,
    time: f32,
    r: &crate::runtime::locomotion::debug::SearchRecord,
) -> std::io::Result<()> {
    let clip_frame = |f: u32| -> (String, String) {
        db.clip_of_frame(f as usize)
            .map_or((String::new(), String::new()), |(c, l)| {
                (
                    db.schema().clip_names[db.clips()[c].name.get() as usize].clone(),
                    l.to_string(),
                )
            })
    };
    let (pc, pf) = clip_frame(r.playing);
    let (cc, cf) = r.chosen.map_or((String::new(), String::new()), clip_frame);
    let outcome = serde_json::to_value(r.outcome)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let num = |v: f32| {
        if v.is_nan() {
            String::new()
        } else {
            format!("{v}")
        }
    };
    write!(
        w,
        "{frame},{time},{},{pc},{pf},{},{},{},{outcome},{cc},{cf},{},{},{}",
        r.character,
        r.forced,
        r.waited,
        r.relaxed,
        if r.chosen.is_some() {
            num(r.cost)
        } else {
            String::new()
        },
        num(r.continue_cost),
        r.exact
    )?;
    for g in &r.groups {
        write!(w, ",{},{}", num(g.chosen), num(g.playing))?;
    }
    let candidates: Vec<String> = r
        .candidates
        .iter()
        .map(|&(f, c)| {
            let (clip, local) = clip_frame(f);
            format!("{clip}:{local}:{c}")
        })
        .collect();
    writeln!(
        w,
        ",{},{},{}",
        candidates.join(";").replace(',', " "),
        r.filter.replace(',', " "),
        r.query
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(";")
    )
}

/// One landed footstep's row in `footsteps.csv`.
fn write_footstep(w: &mut CsvFiles, names: &[String], step: &LandedStep) -> Result<()> {
    let (l, p, q) = (step.landed, step.predicted, step.posed);
    let opt = |v: f32| {
        if v.is_finite() {
            format!("{v:.5}")
        } else {
            String::new()
        }
    };
    writeln!(
        w.footsteps,
        "{},{},{},{:.5},{:.5},{:.5},{},{},{},{:.5},{:.5},{:.5}",
        names[step.character],
        step.foot,
        step.frame,
        l.x,
        l.y,
        l.z,
        opt(p.x),
        opt(p.y),
        opt(p.z),
        q.x,
        q.y,
        q.z
    )
    .map_err(w.io("footsteps.csv"))
}

/// Metrics of one character.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CharacterMetrics {
    /// Name.
    pub name: String,
    /// Height-weighted foot skate of the footbases, mm per frame (every foot-frame).
    pub skate_weighted_mm_per_frame: f64,
    /// The same over planted foot-frames only.
    pub skate_weighted_planted_mm_per_frame: f64,
    /// Planted foot-frames.
    pub planted_foot_frames: usize,
    /// The posed skeleton against the ground.
    #[serde(flatten)]
    pub posed: posed::PosedFigures,
    /// Transitions.
    pub transitions: usize,
    /// Transitions per second.
    pub transitions_per_second: f64,
    /// Corrective steps: planted feet the leg could no longer reach that stepped under the
    /// body before their stance ended.
    pub corrective_steps: usize,
    /// Median time between transitions, seconds (the whole run with fewer than two).
    pub transition_interval_median_s: f64,
    /// Largest distance of a landed footstep from the ground under it, metres.
    pub landing_height_max_m: f64,
    /// How far the posed foot was from the footstep it landed on (a leg that fell short
    /// of it): 95th percentile, metres.
    pub landing_reach_p95_m: f64,
    /// Its largest, metres.
    pub landing_reach_max_m: f64,
    /// Footsteps landed.
    pub footsteps: usize,
    /// Footsteps with a prediction at lift-off.
    pub predicted: usize,
    /// Mean footstep prediction error, metres.
    pub prediction_mean_m: f64,
    /// 95th percentile prediction error, metres.
    pub prediction_p95_m: f64,
    /// Largest prediction error, metres.
    pub prediction_max_m: f64,
    /// Footsteps whose swing no transition interrupted.
    pub uninterrupted: usize,
    /// Mean prediction error of those, metres.
    pub prediction_uninterrupted_mean_m: f64,
    /// Largest prediction error of those, metres.
    pub prediction_uninterrupted_max_m: f64,
    /// RMS lateral deviation of the root from the path, metres.
    pub path_rms_m: f64,
    /// Largest lateral deviation, metres.
    pub path_max_m: f64,
    /// For characters told to stop: root distance from the path's end at the end, metres.
    pub stop_root_m: Option<f64>,
    /// Distance of the feet's midpoint from the path's end at the end, metres.
    pub stop_feet_m: Option<f64>,
    /// Largest foot speed over the last 0.25 s, m/s.
    pub feet_speed_at_end: Option<f64>,
    /// Whether every foot was planted within 1 cm of the ground under it at the end.
    pub stop_feet_planted: Option<bool>,
    /// Whether it came to a stop at the end.
    pub arrived: bool,
    /// Mean trajectory error of the chosen frames, metres.
    pub trajectory_error_m: f64,
    /// Searches that chose a frame.
    pub searches: u32,
}

/// Metrics of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// `retargeted` or `baseline`.
    pub mode: String,
    /// `distance` or `time`.
    pub samples: String,
    /// Frames simulated.
    pub frames: usize,
    /// Time step.
    pub dt: f32,
    /// Over every character: height-weighted skate of the footbases (mm/frame, every
    /// foot-frame weighted equally).
    pub skate_weighted_mm_per_frame: f64,
    /// The same over planted foot-frames.
    pub skate_weighted_planted_mm_per_frame: f64,
    /// The posed skeleton against the ground, over every character.
    #[serde(flatten)]
    pub posed: posed::PosedFigures,
    /// The same for the database clips the characters played, played at the same rate.
    pub source_pops_per_second: f64,
    /// Transitions per character-second.
    pub transitions_per_second: f64,
    /// Corrective steps per character-minute.
    pub corrective_steps_per_minute: f64,
    /// Swings a transition cut short (the foot put down where it was, no prediction
    /// measured), per character-minute.
    pub cut_swings_per_minute: f64,
    /// Median time between a character's transitions, seconds.
    pub transition_interval_median_s: f64,
    /// Landed footsteps' distance from the ground under them: 99th percentile, metres.
    pub landing_height_p99_m: f64,
    /// Its largest, metres.
    pub landing_height_max_m: f64,
    /// How far the posed foot was from the footstep it landed on: 95th percentile, metres.
    pub landing_reach_p95_m: f64,
    /// Its largest, metres.
    pub landing_reach_max_m: f64,
    /// Over every footstep: 95th percentile prediction error (the posed foot where it
    /// landed against the prediction at lift-off), metres.
    pub prediction_p95_m: f64,
    /// Over every footstep: mean prediction error, metres.
    pub prediction_mean_m: f64,
    /// Over every footstep: largest prediction error, metres.
    pub prediction_max_m: f64,
    /// Over every uninterrupted footstep: mean prediction error, metres.
    pub prediction_uninterrupted_mean_m: f64,
    /// Over every uninterrupted footstep: largest prediction error, metres.
    pub prediction_uninterrupted_max_m: f64,
    /// Footsteps, and those with uninterrupted swings.
    pub footsteps: (usize, usize),
    /// Over every frame: RMS lateral deviation, metres.
    pub path_rms_m: f64,
    /// Largest lateral deviation, metres.
    pub path_max_m: f64,
    /// Largest stop error of the root, metres (characters told to stop).
    pub stop_root_max_m: Option<f64>,
    /// Largest stop error of the feet's midpoint, metres.
    pub stop_feet_max_m: Option<f64>,
    /// Whether every character told to stop ended with every foot planted on the ground.
    pub stop_feet_planted: Option<bool>,
    /// Mean trajectory error of the chosen frames, metres.
    pub trajectory_error_m: f64,
    /// Transitions.
    pub transitions: usize,
    /// Searches with an empty candidate set.
    pub no_match: usize,
    /// Median update time, ms.
    pub frame_ms_median: f64,
    /// 99th percentile update time, ms.
    pub frame_ms_p99: f64,
    /// Per character.
    pub characters: Vec<CharacterMetrics>,
}

/// Measures a recording.
pub fn measure(rec: &Recording, scenario: &Scenario, settings: &Settings) -> Result<Summary> {
    let n = rec.names.len();
    let goals = scenario.goals()?;
    let frames = rec.frames;
    let mut chars = Vec::with_capacity(n);
    let (mut skate_sum, mut skate_count) = (0.0f64, 0usize);
    let (mut skate_planted_sum, mut skate_planted_count) = (0.0f64, 0usize);
    let (mut path_sq, mut path_count, mut path_max) = (0.0f64, 0usize, 0.0f64);
    let mut all_pred: Vec<f64> = Vec::new();
    let mut all_reach: Vec<f64> = Vec::new();
    let mut all_clean: Vec<f64> = Vec::new();
    let ground = scenario.build_ground();
    let mut all_posed = posed::PosedSamples::default();
    let mut landing = Vec::new();
    let (mut transitions, mut intervals) = (0usize, Vec::new());
    #[allow(clippy::needless_range_loop)]
    for c in 0..n {
        let mut m = CharacterMetrics {
            name: rec.names[c].clone(),
            arrived: rec.arrived.get(c).copied().unwrap_or(false),
            ..CharacterMetrics::default()
        };
        let meter = rec.meters.get(c).cloned().unwrap_or_default();
        let ((s, cnt), (sp, cp)) = (meter.skate, meter.skate_planted);
        m.skate_weighted_planted_mm_per_frame = if cp > 0 { sp / cp as f64 * 1000.0 } else { 0.0 };
        m.skate_weighted_mm_per_frame = if cnt > 0 {
            s / cnt as f64 * 1000.0
        } else {
            0.0
        };
        skate_sum += s;
        skate_count += cnt;
        skate_planted_sum += sp;
        skate_planted_count += cp;
        // The posed skeleton against the ground.
        let p = posed::measure_character(rec, ground.as_ref(), c);
        m.planted_foot_frames = p.contact.count() as usize;
        m.posed = posed::PosedFigures::of(&p);
        let seconds_c = p.seconds;
        all_posed.append(&p);
        let tf = rec.transition_frames.get(c).map_or(&[][..], |v| &v[..]);
        m.transitions = tf.len();
        transitions += tf.len();
        m.corrective_steps = rec.corrective_steps.get(c).copied().unwrap_or(0);
        m.transitions_per_second = if p.seconds > 0.0 {
            tf.len() as f64 / p.seconds
        } else {
            0.0
        };
        let mut gaps: Vec<f64> = tf
            .windows(2)
            .map(|w| (w[1] - w[0]) as f64 * rec.dt as f64)
            .collect();
        intervals.extend(&gaps);
        m.transition_interval_median_s = if gaps.is_empty() {
            seconds_c
        } else {
            posed::quantile(&mut gaps, 0.5)
        };
        let mut reach = Vec::new();
        for e in rec.footsteps.iter().filter(|e| e.character == c) {
            let h = ground
                .ground_under(e.landed.x, e.landed.z, e.landed.y)
                .map_or(0.0, |g| (e.landed.y - g.height).abs() as f64);
            m.landing_height_max_m = m.landing_height_max_m.max(h);
            landing.push(h);
            reach.push((e.posed - e.landed).length() as f64);
        }
        if !reach.is_empty() {
            m.landing_reach_max_m = reach.iter().copied().fold(0.0, f64::max);
            all_reach.extend(&reach);
            m.landing_reach_p95_m = posed::quantile(&mut reach, 0.95);
        }
        // Against where the posed foot came down (a leg that falls short of its footstep
        // has not landed on it).
        let mut errs: Vec<f64> = rec
            .footsteps
            .iter()
            .filter(|e| e.character == c)
            .inspect(|_| m.footsteps += 1)
            .filter(|e| e.predicted.is_finite())
            .map(|e| (e.posed - e.predicted).length() as f64)
            .collect();
        m.predicted = errs.len();
        let clean: Vec<f64> = rec
            .footsteps
            .iter()
            .filter(|e| e.character == c && e.predicted.is_finite() && !e.interrupted)
            .map(|e| (e.posed - e.predicted).length() as f64)
            .collect();
        m.uninterrupted = clean.len();
        if !clean.is_empty() {
            m.prediction_uninterrupted_mean_m = clean.iter().sum::<f64>() / clean.len() as f64;
            m.prediction_uninterrupted_max_m = clean.iter().copied().fold(0.0, f64::max);
            all_clean.extend(&clean);
        }
        if !errs.is_empty() {
            m.prediction_mean_m = errs.iter().sum::<f64>() / errs.len() as f64;
            m.prediction_max_m = errs.iter().copied().fold(0.0, f64::max);
            all_pred.extend(&errs);
            m.prediction_p95_m = posed::quantile(&mut errs, 0.95);
        }
        let path = &goals[c].path;
        let (sq, metered, mx) = meter.path;
        m.path_rms_m = if metered > 0 {
            (sq / metered as f64).sqrt()
        } else {
            0.0
        };
        m.path_max_m = mx;
        path_sq += sq;
        path_count += metered;
        path_max = path_max.max(mx);
        if goals[c].stop_at_end && meter.frames > 0 {
            let end = path.position(path.length());
            let r = meter.last_root;
            m.stop_root_m = Some(((r[0] - end.x).powi(2) + (r[2] - end.z).powi(2)).sqrt() as f64);
            let feet = &meter.last_feet;
            let mid = feet
                .iter()
                .map(|f| Vec3::new(f[0], 0.0, f[2]))
                .sum::<Vec3>()
                / feet.len().max(1) as f32;
            m.stop_feet_m = Some(Vec3::new(mid.x - end.x, 0.0, mid.z - end.z).length() as f64);
            m.feet_speed_at_end = Some(meter.feet_speed_at_end);
            m.stop_feet_planted = Some(
                !feet.is_empty()
                    && feet
                        .iter()
                        .all(|f| f[4] > 0.5 && (f[1] - f[5]).abs() <= CONTACT_TOLERANCE),
            );
        }
        let (e, k) = rec.trajectory_error.get(c).copied().unwrap_or((0.0, 0));
        m.trajectory_error_m = e;
        m.searches = k;
        chars.push(m);
    }
    let mut ms: Vec<f64> = rec.frame_seconds.iter().map(|s| s * 1000.0).collect();
    let searches: u32 = chars.iter().map(|c| c.searches).sum();
    Ok(Summary {
        scenario: scenario.name.clone(),
        mode: format!("{:?}", settings.mode).to_lowercase(),
        samples: format!("{:?}", settings.samples).to_lowercase(),
        frames,
        dt: rec.dt,
        skate_weighted_mm_per_frame: if skate_count > 0 {
            skate_sum / skate_count as f64 * 1000.0
        } else {
            0.0
        },
        skate_weighted_planted_mm_per_frame: if skate_planted_count > 0 {
            skate_planted_sum / skate_planted_count as f64 * 1000.0
        } else {
            0.0
        },
        posed: posed::PosedFigures::of(&all_posed),
        source_pops_per_second: rec.source_pops_per_second,
        transitions_per_second: if all_posed.seconds > 0.0 {
            transitions as f64 / all_posed.seconds
        } else {
            0.0
        },
        corrective_steps_per_minute: if all_posed.seconds > 0.0 {
            rec.corrective_steps.iter().sum::<usize>() as f64 * 60.0 / all_posed.seconds
        } else {
            0.0
        },
        cut_swings_per_minute: if all_posed.seconds > 0.0 {
            rec.cut_swings.iter().sum::<usize>() as f64 * 60.0 / all_posed.seconds
        } else {
            0.0
        },
        transition_interval_median_s: if intervals.is_empty() {
            all_posed.seconds / n.max(1) as f64
        } else {
            posed::quantile(&mut intervals, 0.5)
        },
        landing_height_max_m: landing.iter().copied().fold(0.0, f64::max),
        landing_height_p99_m: posed::quantile(&mut landing, 0.99),
        landing_reach_max_m: all_reach.iter().copied().fold(0.0, f64::max),
        landing_reach_p95_m: posed::quantile(&mut all_reach, 0.95),
        prediction_mean_m: posed::mean(&all_pred),
        prediction_max_m: all_pred.iter().copied().fold(0.0, f64::max),
        prediction_p95_m: posed::quantile(&mut all_pred, 0.95),
        prediction_uninterrupted_mean_m: if all_clean.is_empty() {
            0.0
        } else {
            all_clean.iter().sum::<f64>() / all_clean.len() as f64
        },
        prediction_uninterrupted_max_m: all_clean.iter().copied().fold(0.0, f64::max),
        footsteps: (rec.footsteps.len(), all_clean.len()),
        path_rms_m: if path_count > 0 {
            (path_sq / path_count as f64).sqrt()
        } else {
            0.0
        },
        path_max_m: path_max,
        stop_root_max_m: chars.iter().filter_map(|c| c.stop_root_m).reduce(f64::max),
        stop_feet_max_m: chars.iter().filter_map(|c| c.stop_feet_m).reduce(f64::max),
        stop_feet_planted: chars
            .iter()
            .filter_map(|c| c.stop_feet_planted)
            .reduce(|a, b| a && b),
        trajectory_error_m: if searches > 0 {
            chars
                .iter()
                .map(|c| c.trajectory_error_m * c.searches as f64)
                .sum::<f64>()
                / searches as f64
        } else {
            0.0
        },
        transitions: rec.transitions,
        no_match: rec.no_match,
        frame_ms_median: posed::quantile(&mut ms, 0.5),
        frame_ms_p99: posed::quantile(&mut ms, 0.99),
        characters: chars,
    })
}

/// The posed-skeleton figures of two runs side by side (name, first, second), as the demo
/// and the README print them.
pub fn posed_rows(a: &Summary, b: &Summary) -> Vec<(&'static str, f64, f64)> {
    let both = |f: &dyn Fn(&Summary) -> f64| (f(a), f(b));
    let rows: [(&'static str, (f64, f64)); 16] = [
        ("contact p99, mm", both(&|s| s.posed.contact_p99_m * 1e3)),
        (
            "contact over 1 cm, %",
            both(&|s| s.posed.contact_over_1cm * 100.0),
        ),
        (
            "planted slide mean, mm/frame",
            both(&|s| s.posed.slide_mean_mm),
        ),
        (
            "planted slide p99, mm/frame",
            both(&|s| s.posed.slide_p99_mm),
        ),
        (
            "penetration, % foot-frames",
            both(&|s| s.posed.penetration * 100.0),
        ),
        (
            "bone length error max, mm",
            both(&|s| s.posed.bone_error_max_m * 1e3),
        ),
        ("pops per second", both(&|s| s.posed.pops_per_second)),
        (
            "largest joint jump, mm",
            both(&|s| s.posed.jump_max_m * 1e3),
        ),
        (
            "transitions per second",
            both(&|s| s.transitions_per_second),
        ),
        (
            "corrective steps per minute",
            both(&|s| s.corrective_steps_per_minute),
        ),
        ("cut swings per minute", both(&|s| s.cut_swings_per_minute)),
        (
            "landing height p99, mm",
            both(&|s| s.landing_height_p99_m * 1e3),
        ),
        (
            "landing reach p95, mm",
            both(&|s| s.landing_reach_p95_m * 1e3),
        ),
        ("prediction p95, mm", both(&|s| s.prediction_p95_m * 1e3)),
        (
            "weighted skate, mm/frame",
            both(&|s| s.skate_weighted_mm_per_frame),
        ),
        (
            "weighted planted skate, mm/frame",
            both(&|s| s.skate_weighted_planted_mm_per_frame),
        ),
    ];
    rows.into_iter().map(|(n, (x, y))| (n, x, y)).collect()
}

fn create(dir: &FsPath, name: &str) -> Result<std::io::BufWriter<std::fs::File>> {
    let p = dir.join(name);
    std::fs::File::create(&p)
        .map(std::io::BufWriter::new)
        .map_err(|e| Error::io(&p, e))
}

/// Writes `summary.json` into `dir` (the run wrote its CSV files there as it went).
pub fn write_summary(dir: &FsPath, summary: &Summary) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let json = crate::error::to_json_pretty(summary)?;
    let p = dir.join("summary.json");
    std::fs::write(&p, json + "\n").map_err(|e| Error::io(&p, e))?;
    Ok(())
}
