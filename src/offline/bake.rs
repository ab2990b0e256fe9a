//! Baking a database: BVH files in, one `.ffdb` file out.
//!
//! Per clip, in parallel (rayon): import, optional mirror, stride analysis, raw features.
//! Then, in input order (so the bytes never depend on thread count or timing): quantise the
//! poses, normalise the features per group, fold the weights in, lay every per-frame
//! quantity out as a column, build the search index, and stream each section into the file
//! as it is made (through a temporary name, synced and renamed into place).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use rayon::prelude::*;
use zerocopy::IntoBytes;
use zerocopy::little_endian::{F32, I32, U32, U64};

use crate::anim::fk::pose_to_model;
use crate::anim::{Clip, PoseColumns, Skeleton};
use crate::db::format::{
    BLOCK, ClipRecord, Counts, Layout, RootColumn, SectionKind, StrideRecord, TRAJECTORY_COLUMNS,
    TRAJECTORY_FLAGS, TRAJECTORY_STRIDE, TrajectoryColumn, align_up, clip_flags, dequantise,
    frame_flags, quantise,
};
use crate::db::schema::{
    FeatureGroup, JointInfo, LegInfo, PointInfo, PoseInfo, Schema, SkeletonInfo,
};
use crate::db::write::DatabaseWriter;
use crate::error::{Error, Result};
use crate::offline::ImportedClip;
use crate::offline::features::{ClipFeatures, FeatureConfig, clip_features, layout};
use crate::offline::import::{ImportOptions, import_clip};
use crate::offline::mirror::mirror_clip;
use crate::offline::rig_detect::name_words;
use crate::offline::strides::{
    AnalysisOptions, ClipAnalysis, LoopMode, analyse, detect_loop, runs_in_air,
};
use crate::search::index::build::{IndexInput, build, standard_box_sets};

/// Settings of a bake (`footfall bake --config CFG`, TOML).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct BakeConfig {
    /// Also bake the left/right mirror image of every clip.
    pub mirror: bool,
    /// Features, weights and channels.
    pub features: FeatureConfig,
    /// Allow clips of skeletons with different joints (names or hierarchy) in one
    /// database. A character then changes skeleton when motion matching moves it between
    /// them, so this is for search-only uses; by default such a bake is refused.
    pub allow_mixed_skeletons: bool,
    /// Metres per file unit of every input (`None`: guessed per clip from its standing
    /// height; `footfall bake --scale`).
    pub scale_to_metres: Option<f32>,
    /// A rig file for every input instead of leg detection (`None`: a rig file beside each
    /// clip, else detection; `footfall bake --rig`).
    pub rig_file: Option<std::path::PathBuf>,
}

impl BakeConfig {
    /// Reads a TOML configuration file.
    pub fn read(path: &Path) -> Result<BakeConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text)
            .map_err(|e| Error::InvalidArgument(format!("{}: {e}", path.display())))
    }
}

/// The clip files named by `inputs`: files as given (a glTF file's animation as
/// `FILE.glb#Animation`), folders searched recursively for `*.bvh`, `*.glb` and `*.gltf`;
/// sorted, without duplicates.
pub fn collect_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
        for e in entries {
            let p = e.map_err(|e| Error::io(dir, e))?.path();
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh"))
                || crate::offline::gltf::is_gltf(&p)
            {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for i in inputs {
        if i.is_dir() {
            walk(i, &mut out)?;
        } else if i.is_file() || crate::offline::import::split_animation(i).1.is_some() {
            out.push(i.clone());
        } else {
            return Err(Error::InvalidArgument(format!(
                "{}: no such file or folder",
                i.display()
            )));
        }
    }
    out.sort();
    out.dedup();
    // An animation of a file that is an input as a whole is baked with it, once.
    let split: Vec<_> = out
        .iter()
        .map(|p| crate::offline::import::split_animation(p))
        .collect();
    let whole: std::collections::HashSet<PathBuf> = split
        .iter()
        .filter(|(_, animation)| animation.is_none())
        .filter_map(|(file, _)| std::fs::canonicalize(file).ok())
        .collect();
    let out: Vec<PathBuf> = out
        .into_iter()
        .zip(&split)
        .filter(|(_, (file, animation))| {
            animation.is_none() || std::fs::canonicalize(file).map_or(true, |f| !whole.contains(&f))
        })
        .map(|(p, _)| p)
        .collect();
    if out.is_empty() {
        return Err(Error::InvalidArgument(
            "no .bvh, .glb or .gltf files among the inputs".into(),
        ));
    }
    Ok(out)
}

/// One clip ready to be written.
struct Prepared {
    /// The clip, without its poses (encoded into `poses`; the model-space ones dropped).
    clip: ImportedClip,
    /// Frames.
    frames: usize,
    /// The stored poses, taken when they are written.
    poses: EncodedPoses,
    /// Their largest joint position error, metres.
    max_pose_error: f32,
    analysis: ClipAnalysis,
    features: ClipFeatures,
    tags: Vec<String>,
    /// Per frame: which of [`FRAME_TAGS`] it has (bit `i` for `FRAME_TAGS[i]`).
    frame_tags: Vec<u8>,
    mirrored: bool,
    /// Per joint, the bone it holds (see [`held_bones`]).
    bones: Vec<Option<Vec3>>,
}

pub use crate::db::schema::{FRAME_TAGS, LOW_BODY, OFF_FLOOR};

/// How low the hips may be, in leg lengths (hip to ankle at rest) above the floor, before
/// a frame is [`LOW_BODY`].
pub const LOW_BODY_HIPS: f32 = 0.6;

/// How high above the clip's floor a plant is off it, metres.
pub const OFF_FLOOR_HEIGHT: f32 = 0.05;

/// How long every foot may be in the air before the clip is jumping, seconds.
pub const OFF_FLOOR_FLIGHT: f32 = 0.3;

/// Frames this close to off-floor frames are off-floor too (stepping up, landing), seconds.
pub const OFF_FLOOR_MARGIN: f32 = 0.2;

/// A swing lifts its foot over something when the foot's lower sole point rises higher than
/// this many leg lengths while the foot is ahead of its hip (by [`HIGH_STEP_AHEAD`])...
pub const HIGH_STEP_CLEARANCE: f32 = 0.3;

/// ... and higher than this many times the clip's median swing does there.
pub const HIGH_STEP_OVER_MEDIAN: f32 = 3.0;

/// How far ahead of its hip a foot counts for [`HIGH_STEP_CLEARANCE`], leg lengths (a
/// running foot kicked up behind the body is not stepping over anything).
pub const HIGH_STEP_AHEAD: f32 = 0.2;

/// The [`FRAME_TAGS`] of every frame of an analysed clip.
fn frame_tag_bits(clip: &ImportedClip, analysis: &ClipAnalysis) -> Vec<u8> {
    let frames = clip.clip.frames();
    let fps = clip.clip.fps() as f32;
    let margin = (OFF_FLOOR_MARGIN * fps).round() as usize;
    let widen = |marks: &mut Vec<bool>| {
        let marked: Vec<usize> = (0..frames).filter(|&f| marks[f]).collect();
        for f in marked {
            marks[f.saturating_sub(margin)..(f + margin + 1).min(frames)].fill(true);
        }
    };
    let loop_period = analysis.looping.map(|l| l.period);
    let mut off = off_floor_frames(frames, fps, &analysis.plants, loop_period);
    for (f, high) in high_step_frames(clip, analysis).into_iter().enumerate() {
        off[f] |= high;
    }
    widen(&mut off);
    let legs = clip.rig.legs.len();
    let leg_length = (0..legs)
        .map(|l| crate::offline::strides::leg_length(clip, l))
        .sum::<f32>()
        / legs.max(1) as f32;
    let mut low: Vec<bool> = (0..frames)
        .map(|f| {
            let hips = clip
                .rig
                .legs
                .iter()
                .map(|l| clip.model.translation(l.hip, f).y)
                .sum::<f32>()
                / legs.max(1) as f32;
            legs > 0 && hips < LOW_BODY_HIPS * leg_length
        })
        .collect();
    widen(&mut low);
    off.iter()
        .zip(&low)
        .map(|(&o, &l)| u8::from(o) | u8::from(l) << 1)
        .collect()
}

/// The frames of swings that lift a foot over something (an obstacle stepped over): the
/// foot's lower sole point, while the foot is [`HIGH_STEP_AHEAD`] of its hip, higher than
/// [`HIGH_STEP_CLEARANCE`] leg lengths and [`HIGH_STEP_OVER_MEDIAN`] times the clip's median
/// swing. Swings touching the clip's ends (plants unknown) are left alone.
fn high_step_frames(clip: &ImportedClip, analysis: &ClipAnalysis) -> Vec<bool> {
    let frames = clip.clip.frames();
    let mut high = vec![false; frames];
    // Per swing: its leg, its frames and how high it lifts the foot ahead of the hip.
    let mut swings = Vec::new();
    for (leg, fb) in analysis.footbase.iter().enumerate() {
        let (Some(plants), Some(rig)) = (analysis.plants.get(leg), clip.rig.legs.get(leg)) else {
            continue;
        };
        let length = crate::offline::strides::leg_length(clip, leg);
        let short = [fb.position.len(), fb.heel_height.len(), fb.toe_height.len()]
            .iter()
            .any(|&l| l < frames);
        if length.is_nan() || length <= 0.0 || short {
            continue;
        }
        let mut planted = vec![false; frames];
        for p in plants {
            let (a, b) = (p.start.min(frames), p.end.saturating_add(1).min(frames));
            if a < b {
                planted[a..b].fill(true);
            }
        }
        for run in runs_in_air(frames, |f| planted[f]) {
            if run.start == 0 || run.end == frames {
                continue;
            }
            let lift = run
                .clone()
                .filter(|&f| {
                    let hip = clip.model.translation(rig.hip, f);
                    let forward = clip.root_motion.rotation(f) * glam::Vec3::Z;
                    (fb.position[f] - hip).dot(forward) > HIGH_STEP_AHEAD * length
                })
                .map(|f| fb.heel_height[f].min(fb.toe_height[f]) / length)
                .fold(0.0f32, f32::max);
            swings.push((run, lift));
        }
    }
    let mut lifts: Vec<f32> = swings
        .iter()
        .map(|s| s.1)
        .filter(|l| l.is_finite())
        .collect();
    if lifts.is_empty() {
        return high;
    }
    lifts.sort_by(f32::total_cmp);
    let median = lifts[lifts.len() / 2];
    let limit = HIGH_STEP_CLEARANCE.max(HIGH_STEP_OVER_MEDIAN * median);
    for (range, lift) in swings {
        if lift > limit {
            high[range].fill(true);
        }
    }
    high
}

/// Which frames of an analysed clip are off its floor (see [`OFF_FLOOR`]), before the
/// margin.
fn off_floor_frames(
    frames: usize,
    fps: f32,
    plants: &[Vec<crate::offline::strides::Plant>],
    loop_period: Option<usize>,
) -> Vec<bool> {
    let mut off = vec![false; frames];
    let mut planted = vec![false; frames];
    for p in plants.iter().flatten() {
        for f in p.start..=p.end.min(frames.saturating_sub(1)) {
            planted[f] = true;
            off[f] |= p.position.y > OFF_FLOOR_HEIGHT;
        }
    }
    // Flights inside the clip (not touching its ends, where the plants are unknown). A
    // loop's flights shorter than half its cycle are its gait's, repeated every cycle (a
    // cartoon run's bounds), not a jump out of it.
    let longest = (OFF_FLOOR_FLIGHT * fps).ceil() as usize;
    let gait = |len: usize| loop_period.is_some_and(|p| 2 * len < p);
    for run in runs_in_air(frames, |f| planted[f]) {
        if run.start > 0 && run.end < frames && run.len() > longest && !gait(run.len()) {
            off[run].fill(true);
        }
    }
    off
}

/// Tags of a clip: the words of its file name (without numbers), plus those listed in a
/// `<clip>.tags` sidecar file (whitespace or comma separated).
fn clip_tags(path: &Path, name: &str) -> Result<Vec<String>> {
    let mut tags: Vec<String> = name_words(name)
        .into_iter()
        .filter(|w| w.len() > 1 && !w.chars().all(|c| c.is_ascii_digit()))
        .collect();
    let sidecar = crate::offline::import::split_animation(path)
        .0
        .with_extension("tags");
    if !path.as_os_str().is_empty() && sidecar.is_file() {
        let text = std::fs::read_to_string(&sidecar).map_err(|e| Error::io(&sidecar, e))?;
        tags.extend(
            text.split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty())
                .map(|t| t.to_lowercase()),
        );
    }
    tags.sort();
    tags.dedup();
    Ok(tags)
}

/// One imported clip (or mirror image) before analysis.
struct Imported {
    clip: ImportedClip,
    tags: Vec<String>,
    mirrored: bool,
    /// Per joint, the bone it holds (see [`held_bones`]).
    bones: Vec<Option<Vec3>>,
}

/// The clip without its model-space poses: every imported clip is held until the bake
/// writes, and `prepare` makes them again for one clip at a time.
fn drop_model(mut c: Imported) -> Imported {
    c.clip.model = PoseColumns::default();
    c
}

/// Imports one file (and its mirror image if configured).
fn import_file(path: &Path, config: &BakeConfig) -> Result<Vec<Imported>> {
    let options = ImportOptions {
        scale_to_metres: config.scale_to_metres,
        rig_file: config.rig_file.clone(),
        ..ImportOptions::default()
    };
    let mut out = Vec::new();
    for clip in crate::offline::import::import_named(path, &options)? {
        if clip.clip.frames() == 0 {
            return Err(Error::InvalidArgument(format!(
                "{}: no motion frames: nothing to bake",
                clip.clip.name
            )));
        }
        let tags = clip_tags(path, &clip.clip.name)?;
        out.extend(with_mirror(clip, tags, config)?);
    }
    Ok(out)
}

/// An imported clip and, if configured, its mirror image.
fn with_mirror(
    clip: ImportedClip,
    tags: Vec<String>,
    config: &BakeConfig,
) -> Result<Vec<Imported>> {
    let mirrored = if config.mirror {
        let m = import_clip(
            mirror_clip(&clip.clip),
            &clip.clip.name,
            clip.rig_file.clone(),
            &ImportOptions {
                scale_to_metres: Some(1.0),
                ..Default::default()
            },
        )?;
        let mut mtags = tags.clone();
        mtags.push("mirror".into());
        Some(Imported {
            bones: held_bones(&m.clip),
            clip: m,
            tags: mtags,
            mirrored: true,
        })
    } else {
        None
    };
    let original = Imported {
        bones: held_bones(&clip.clip),
        clip,
        tags,
        mirrored: false,
    };
    Ok(std::iter::once(original)
        .chain(mirrored)
        .map(drop_model)
        .collect())
}

/// Clips of one skeleton share its sole points: those of the clip with the most frames
/// of feet standing flat (a walk calibrates them better than a sprint on the toes), so
/// every clip's footbases and the runtime's sole points agree.
fn share_sole_points(clips: &mut [Imported]) {
    let (group_of, firsts) = skeleton_groups(
        clips
            .iter()
            .map(|c| (&c.clip.clip.skeleton, &c.bones[..], c.mirrored)),
    );
    for g in 0..firsts.len() {
        let members: Vec<usize> = (0..clips.len()).filter(|&i| group_of[i] == g).collect();
        let score = |i: usize| -> usize {
            clips[i]
                .clip
                .rig
                .legs
                .iter()
                .map(|l| l.calibration_frames)
                .min()
                .unwrap_or(0)
        };
        let Some(best) = members
            .iter()
            .copied()
            .max_by_key(|&i| (score(i), usize::MAX - i))
        else {
            continue;
        };
        if score(best) == 0 {
            continue;
        }
        let legs = clips[best].clip.rig.legs.clone();
        for &i in &members {
            let rig = &mut clips[i].clip.rig;
            if rig.legs.len() != legs.len() {
                continue;
            }
            for (mine, shared) in rig.legs.iter_mut().zip(&legs) {
                if mine.chain() == shared.chain() && mine.calibration_frames > 0 {
                    mine.heel = shared.heel;
                    mine.toe_tip = shared.toe_tip;
                    mine.foot_length = shared.foot_length;
                    mine.calibration_frames = shared.calibration_frames;
                }
            }
        }
    }
}

/// Stride analysis, features and frame tags of one imported clip.
fn prepare(c: Imported, config: &BakeConfig) -> Prepared {
    let mut clip = c.clip;
    if clip.model.frames() != clip.clip.frames() {
        // Dropped after import (see `drop_model`): made again for the analysis.
        clip.model = clip.clip.model_poses();
    }
    // A closed loop (its last frame repeats its first) is stored open, as the database's
    // looping clips play: their first frame follows their last (else the repeated frame
    // plays twice, and the root and the feet stall and then jump at every seam).
    // (The loop found once: the analysis is told, rather than detecting it again.)
    let looping = detect_loop(&clip.model, &clip.root_motion);
    if looping.is_some_and(|l| l.closed) {
        clip.drop_last_frame();
    }
    let options = AnalysisOptions {
        looping: if looping.is_some() {
            LoopMode::Always
        } else {
            LoopMode::Never
        },
        ..AnalysisOptions::default()
    };
    let analysis = analyse(&clip, &options);
    let features = clip_features(&clip, &analysis, &config.features);
    let frame_tags = frame_tag_bits(&clip, &analysis);
    // What the file stores of the analysis: the strides and trajectories.
    let mut analysis = analysis;
    analysis.footbase = Vec::new();
    analysis.plants = Vec::new();
    // The poses as the file stores them; then neither the local nor the model-space ones
    // are held any longer (a bake holds every clip until it writes).
    let frames = clip.clip.frames();
    let poses = encode_poses(&clip.clip);
    clip.model = PoseColumns::default();
    clip.clip.local = PoseColumns::default();
    Prepared {
        clip,
        frames,
        max_pose_error: poses.max_error,
        poses,
        analysis,
        features,
        tags: c.tags,
        frame_tags,
        mirrored: c.mirrored,
        bones: c.bones,
    }
}

/// Shares sole points within skeletons and analyses every clip, in parallel.
fn prepare_all(mut clips: Vec<Imported>, config: &BakeConfig) -> Vec<Prepared> {
    share_sole_points(&mut clips);
    clips.into_par_iter().map(|c| prepare(c, config)).collect()
}

/// Bakes clips that are already imported (tags from their names), in parallel, into
/// database bytes.
pub fn bake_imported(
    clips: Vec<ImportedClip>,
    config: &BakeConfig,
) -> Result<(Vec<u8>, BakeReport)> {
    to_bytes(prepare_imported(clips, config)?, config)
}

/// Mirrors (if asked) and prepares clips already imported.
fn prepare_imported(clips: Vec<ImportedClip>, config: &BakeConfig) -> Result<Vec<Prepared>> {
    validate_config(config)?;
    let imported: Vec<Vec<Imported>> = clips
        .into_par_iter()
        .map(|c| {
            if c.clip.frames() == 0 {
                return Err(Error::InvalidArgument(format!(
                    "{}: no motion frames: nothing to bake",
                    c.clip.name
                )));
            }
            let tags = clip_tags(Path::new(""), &c.clip.name)?;
            with_mirror(c, tags, config)
        })
        .collect::<Result<_>>()?;
    Ok(prepare_all(
        imported.into_iter().flatten().collect(),
        config,
    ))
}

/// Writes a database into memory.
fn to_bytes(mut clips: Vec<Prepared>, config: &BakeConfig) -> Result<(Vec<u8>, BakeReport)> {
    let mut out = std::io::Cursor::new(Vec::new());
    let report = write_database(&mut clips, config, &mut out).map_err(|e| match e {
        WriteError::Bake(e) => e,
        WriteError::Io(e) => Error::io("<memory>", e),
    })?;
    Ok((out.into_inner(), report))
}

fn validate_config(config: &BakeConfig) -> Result<()> {
    for (name, v) in [
        ("distances", &config.features.distances),
        ("times", &config.features.times),
    ] {
        if v.len() > 8 || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(Error::InvalidArgument(format!(
                "features.{name}: at most 8 positive values, got {v:?}"
            )));
        }
    }
    let f = &config.features;
    for (name, v) in [("end_zone", f.end_zone), ("entry_lead", f.entry_lead)] {
        if !(v.is_finite() && (0.0..=60.0).contains(&v)) {
            return Err(Error::InvalidArgument(format!(
                "features.{name}: seconds from 0 to 60, got {v}"
            )));
        }
    }
    Ok(())
}

/// What a bake produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BakeReport {
    /// Clips baked (mirrors included).
    pub clips: usize,
    /// Frames baked.
    pub frames: usize,
    /// Feature dimensions.
    pub dims: usize,
    /// File size, bytes.
    pub bytes: usize,
    /// Bytes per section.
    pub sections: Vec<(String, usize)>,
    /// Largest joint position error of the stored poses, metres.
    pub max_pose_error: f32,
}

/// Imports, analyses and prepares every clip of `inputs`.
fn import_all(
    inputs: &[PathBuf],
    config: &BakeConfig,
    on_clip: &(dyn Fn() + Sync),
) -> Result<Vec<Prepared>> {
    let files = collect_inputs(inputs)?;
    validate_config(config)?;
    let imported: Vec<Vec<Imported>> = files
        .par_iter()
        .map(|p| {
            let r = import_file(p, config);
            on_clip();
            r
        })
        .collect::<Result<_>>()?;
    Ok(prepare_all(
        imported.into_iter().flatten().collect(),
        config,
    ))
}

/// Bakes the BVH files `inputs` (files or folders) into database bytes. `on_clip` is
/// called once per imported file (for a progress bar).
pub fn bake_to_bytes(
    inputs: &[PathBuf],
    config: &BakeConfig,
    on_clip: &(dyn Fn() + Sync),
) -> Result<(Vec<u8>, BakeReport)> {
    to_bytes(import_all(inputs, config, on_clip)?, config)
}

/// Bakes into `out`, streaming the sections into the file as they are made (through a
/// temporary name, synced and renamed into place).
pub fn bake_file(
    inputs: &[PathBuf],
    out: &Path,
    config: &BakeConfig,
    on_clip: &(dyn Fn() + Sync),
) -> Result<BakeReport> {
    to_file(import_all(inputs, config, on_clip)?, out, config)
}

/// Writes a database into `out`, streamed, through a temporary name.
fn to_file(mut clips: Vec<Prepared>, out: &Path, config: &BakeConfig) -> Result<BakeReport> {
    crate::offline::write_atomically_with(out, |file| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        write_database(&mut clips, config, &mut w).map_err(|e| match e {
            WriteError::Bake(e) => e,
            WriteError::Io(e) => Error::io(out, e),
        })
    })
}

/// Why writing a database stopped: the inputs, or the output.
enum WriteError {
    Bake(Error),
    Io(std::io::Error),
}

impl From<Error> for WriteError {
    fn from(e: Error) -> Self {
        WriteError::Bake(e)
    }
}

impl From<std::io::Error> for WriteError {
    fn from(e: std::io::Error) -> Self {
        WriteError::Io(e)
    }
}

/// Per joint of a clip, the bone it holds: its rest offset, for a joint no position
/// channel sets; else its translation, when no frame moves it more than
/// [`HELD_TRANSLATION`] from the first frame's (`None` for a joint the clip moves: a root
/// or hips whose channels carry the take along).
fn held_bones(clip: &Clip) -> Vec<Option<Vec3>> {
    clip.skeleton
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            if !joint.has_position_channels() {
                return Some(joint.offset);
            }
            let first = clip.local.translation(j, 0);
            (0..clip.frames())
                .all(|f| (clip.local.translation(j, f) - first).length() <= HELD_TRANSLATION)
                .then_some(first)
        })
        .collect()
}

/// How far a translation set by position channels may move, and two such held
/// translations differ, and still be one bone, metres (a mirror image's are rebuilt from
/// its mirrored model space, a few tenths of a micrometre apart from take to take).
const HELD_TRANSLATION: f32 = 1e-5;

/// Whether two clips' skeletons are one: the same joint names and parents, and the same
/// bones (see [`held_bones`]; rest offsets exactly, held translations within
/// [`HELD_TRANSLATION`]): a joint either clip moves is the same whatever its rest offset,
/// which is then only where a take began (its position channels replace it; it is stored
/// frame by frame). Every other difference makes another skeleton.
fn same_skeleton(a: (&Skeleton, &[Option<Vec3>]), b: (&Skeleton, &[Option<Vec3>])) -> bool {
    let ((sa, ba), (sb, bb)) = (a, b);
    sa.joints.len() == sb.joints.len()
        && sa
            .joints
            .iter()
            .zip(&sb.joints)
            .zip(ba.iter().zip(bb))
            .all(|((ja, jb), bones)| {
                ja.name == jb.name
                    && ja.parent == jb.parent
                    && match bones {
                        (None, _) | (_, None) => true,
                        (Some(x), Some(y))
                            if ja.has_position_channels() || jb.has_position_channels() =>
                        {
                            (*x - *y).abs().max_element() <= HELD_TRANSLATION
                        }
                        (Some(x), Some(y)) => x == y,
                    }
            })
}

/// A clip as its skeleton group sees it: its skeleton, the bones it holds and whether it
/// is a mirror image.
type GroupKey<'a> = (&'a Skeleton, &'a [Option<Vec3>], bool);

/// The index of each clip's skeleton group (groups in order of first appearance) and each
/// group's first clip, from the clips' skeletons and held bones. A mirror image stays in a
/// group of its own even when its skeleton is the original's (a symmetric rig): its sole
/// points are the mirror of the original's, not the same.
fn skeleton_groups<'a>(clips: impl IntoIterator<Item = GroupKey<'a>>) -> (Vec<usize>, Vec<usize>) {
    let mut firsts: Vec<(usize, GroupKey<'a>)> = Vec::new();
    let mut group_of = Vec::new();
    for (i, clip) in clips.into_iter().enumerate() {
        let (s, bones, mirrored) = clip;
        let g = match firsts
            .iter()
            .position(|&(_, (fs, fb, fm))| fm == mirrored && same_skeleton((fs, fb), (s, bones)))
        {
            Some(g) => g,
            None => {
                firsts.push((i, clip));
                firsts.len() - 1
            }
        };
        group_of.push(g);
    }
    (group_of, firsts.into_iter().map(|(i, _)| i).collect())
}

/// A clip's poses as the file stores them, before the skeleton's animated-translation
/// joints are known (the union over its clips).
#[derive(Debug, Default)]
struct EncodedPoses {
    /// Quantised rotations, `[frame][joint]`, `i16 × 4` little-endian.
    rotations: Vec<u8>,
    /// Per joint: its translation moves in this clip (more than 10 µm from the rest offset).
    translated: Vec<bool>,
    /// The translations of the `translated` joints, frame by frame in joint order.
    translations: Vec<Vec3>,
    /// The largest joint position error of the stored poses (with the joints that do not
    /// move at their rest offsets), metres.
    max_error: f32,
}

/// Quantises a clip's poses and measures their error (both poses, original and decoded,
/// taken to model space frame by frame: no whole-clip copies).
fn encode_poses(clip: &Clip) -> EncodedPoses {
    let n = clip.frames();
    let joints = clip.skeleton.joint_count();
    let parents: Vec<Option<usize>> = clip.skeleton.joints.iter().map(|j| j.parent).collect();
    let order: Vec<usize> = (0..joints).collect();
    let rest: Vec<Vec3> = clip.skeleton.joints.iter().map(|j| j.offset).collect();
    let translated: Vec<bool> = (0..joints)
        .map(|j| (0..n).any(|f| (clip.local.translation(j, f) - rest[j]).length() > 1e-5))
        .collect();
    let mut rotations = Vec::with_capacity(n * 8 * joints);
    let mut translations = Vec::with_capacity(n * translated.iter().filter(|&&t| t).count());
    let (mut rot, mut pos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    let (mut drot, mut dpos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    let (mut mrot, mut mpos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    let (mut nrot, mut npos) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    let mut max_error = 0.0f32;
    for f in 0..n {
        for j in 0..joints {
            let q = quantise(clip.local.rotation(j, f));
            for c in q {
                rotations.extend_from_slice(&c.to_le_bytes());
            }
            rot[j] = clip.local.rotation(j, f);
            pos[j] = clip.local.translation(j, f);
            drot[j] = dequantise(q);
            dpos[j] = if translated[j] { pos[j] } else { rest[j] };
            if translated[j] {
                translations.push(pos[j]);
            }
        }
        pose_to_model(&parents, &order, &rot, &pos, &mut mrot, &mut mpos);
        pose_to_model(&parents, &order, &drot, &dpos, &mut nrot, &mut npos);
        for (a, b) in mpos.iter().zip(&npos) {
            max_error = max_error.max((*a - *b).length());
        }
    }
    EncodedPoses {
        rotations,
        translated,
        translations,
        max_error,
    }
}

/// A clip's bytes in the `Poses` section: its rotations, then per frame the translations
/// of its skeleton's animated-translation joints (`skeleton_translated`, the union over the
/// skeleton's clips; one this clip does not move is at its rest offset), padded to 8.
fn pose_bytes(
    poses: &EncodedPoses,
    frames: usize,
    skeleton: &Skeleton,
    skeleton_translated: &[usize],
) -> Vec<u8> {
    let mine = poses.translated.iter().filter(|&&t| t).count();
    let mut bytes = Vec::with_capacity(align_up(
        poses.rotations.len() + 12 * frames * skeleton_translated.len(),
        8,
    ));
    bytes.extend_from_slice(&poses.rotations);
    // Position of each joint's translation within a frame of `translations`.
    let mut slot = vec![usize::MAX; poses.translated.len()];
    let mut k = 0;
    for (j, &t) in poses.translated.iter().enumerate() {
        if t {
            slot[j] = k;
            k += 1;
        }
    }
    for f in 0..frames {
        for &j in skeleton_translated {
            let t = match slot[j] {
                usize::MAX => skeleton.joints[j].offset,
                s => poses.translations[f * mine + s],
            };
            for c in t.to_array() {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    bytes.resize(align_up(bytes.len(), 8), 0);
    bytes
}

/// The leg names every clip shares (a database holds one kind of character).
fn leg_names(clips: &[Prepared]) -> Result<Vec<String>> {
    let first = clips
        .first()
        .ok_or_else(|| Error::InvalidArgument("nothing to bake".into()))?;
    let leg_names: Vec<String> = first.clip.rig.legs.iter().map(|l| l.name.clone()).collect();
    let legs = leg_names.len();
    if legs > 8 {
        return Err(Error::Unsupported(format!(
            "{legs} legs; a database holds at most 8"
        )));
    }
    for c in clips {
        let names: Vec<&String> = c.clip.rig.legs.iter().map(|l| &l.name).collect();
        if names.len() != legs {
            return Err(Error::InvalidArgument(format!(
                "{} has {} legs ({names:?}) but {} has {legs} ({leg_names:?}); a database holds one kind of character",
                c.clip.clip.name,
                names.len(),
                first.clip.clip.name
            )));
        }
    }
    Ok(leg_names)
}

/// The skeletons (deduplicated, with their animated-translation joints) and each clip's;
/// different skeletons are refused unless `allow_mixed`.
fn skeletons(clips: &[Prepared], allow_mixed: bool) -> Result<(Vec<usize>, Vec<SkeletonInfo>)> {
    // Skeletons (deduplicated) and their animated-translation joints.
    let (skeleton_of, firsts) = skeleton_groups(
        clips
            .iter()
            .map(|c| (&c.clip.clip.skeleton, &c.bones[..], c.mirrored)),
    );
    let mut skeletons: Vec<(&ImportedClip, Vec<bool>)> = firsts
        .iter()
        .map(|&i| {
            (
                &clips[i].clip,
                vec![false; clips[i].clip.clip.skeleton.joint_count()],
            )
        })
        .collect();
    for (c, &idx) in clips.iter().zip(&skeleton_of) {
        let (first, translated) = &mut skeletons[idx];
        for (j, (t, &mine)) in translated.iter_mut().zip(&c.poses.translated).enumerate() {
            // A joint whose offset is not the skeleton's (one a channel sets) is stored
            // frame by frame, where this clip writes its own offset.
            *t |= mine
                || c.clip.clip.skeleton.joints[j].offset != first.clip.skeleton.joints[j].offset;
        }
    }
    let mut skeleton_infos: Vec<SkeletonInfo> = skeletons
        .iter()
        .map(|(c, translated)| SkeletonInfo {
            joints: c
                .clip
                .skeleton
                .joints
                .iter()
                .enumerate()
                .map(|(j, joint)| JointInfo {
                    name: joint.name.clone(),
                    parent: joint.parent,
                    offset: joint.offset.to_array(),
                    translated: translated[j],
                })
                .collect(),
            legs: c
                .rig
                .legs
                .iter()
                .map(|l| LegInfo {
                    name: l.name.clone(),
                    chain: [l.hip, l.knee, l.ankle],
                    toe: l.toe,
                    heel: PointInfo {
                        joint: l.heel.joint,
                        offset: l.heel.offset.to_array(),
                    },
                    toe_tip: PointInfo {
                        joint: l.toe_tip.joint,
                        offset: l.toe_tip.offset.to_array(),
                    },
                    foot_length: l.foot_length,
                })
                .collect(),
        })
        .collect();
    // The skeletons of one family (the same joint names and parents: a clip and its mirror
    // image) animate the same translations: the runtime blends a joint across a transition
    // in one way for the whole family (the soldier's mirrored right thumb tip, translated
    // only in the mirror, jumped 0.67 m at every transition to the original).
    for a in 0..skeleton_infos.len() {
        let family: Vec<usize> = (0..skeleton_infos.len())
            .filter(|&b| skeleton_infos[a].same_joints(&skeleton_infos[b]))
            .collect();
        for j in 0..skeleton_infos[a].joints.len() {
            let translated = family
                .iter()
                .any(|&b| skeleton_infos[b].joints[j].translated);
            for &b in &family {
                skeleton_infos[b].joints[j].translated = translated;
            }
        }
    }
    if !allow_mixed
        && let Some(k) = skeleton_infos
            .iter()
            .position(|s| !s.same_joints(&skeleton_infos[0]))
    {
        // A character must never change skeleton mid-run.
        let name = |s: usize| {
            let c = skeleton_of.iter().position(|&x| x == s).unwrap_or(0);
            clips[c].clip.clip.name.as_str()
        };
        let root = |s: usize| {
            skeleton_infos[s]
                .joints
                .first()
                .map_or("", |j| j.name.as_str())
        };
        return Err(Error::InvalidArgument(format!(
            "the clips have different skeletons: {} ({} joints, root {:?}) and {} ({} joints, root {:?}); \
             a character would change skeleton mid-run. Bake each skeleton into its own database, \
             or set allow_mixed_skeletons = true in the bake configuration for a search-only database",
            name(0),
            skeleton_infos[0].joints.len(),
            root(0),
            name(k),
            skeleton_infos[k].joints.len(),
            root(k),
        )));
    }

    Ok((skeleton_of, skeleton_infos))
}

/// The tag names: the frame tags some frame has, then the most common clip tags (64 in all),
/// sorted.
fn tag_names(clips: &[Prepared]) -> Vec<String> {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for c in clips {
        for t in &c.tags {
            if !FRAME_TAGS.contains(&t.as_str()) {
                *counts.entry(t.as_str()).or_default() += 1;
            }
        }
    }
    let mut by_count: Vec<(&str, usize)> = counts.into_iter().collect();
    by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    let mut tags: Vec<String> = FRAME_TAGS
        .iter()
        .enumerate()
        .filter(|(i, _)| {
            clips
                .iter()
                .any(|c| c.frame_tags.iter().any(|b| b >> i & 1 != 0))
        })
        .map(|(_, t)| t.to_string())
        .collect();
    tags.extend(
        by_count
            .iter()
            .take(64 - tags.len())
            .map(|(t, _)| t.to_string()),
    );
    tags.sort();
    tags
}

/// Feature normalisation: the groups (scale and folded weight), the column names, the mean
/// per dimension, and the factor turning a centred raw value into a stored one.
struct Normalisation {
    groups: Vec<FeatureGroup>,
    columns: Vec<String>,
    mean: Vec<f32>,
    factor: Vec<f32>,
}

/// Mean per dimension, one standard deviation per group, weights folded in.
fn normalisation(
    clips: &[Prepared],
    groups_layout: &[(&str, Vec<String>)],
    fc: &FeatureConfig,
    dims: usize,
    frames: usize,
) -> Normalisation {
    let mut mean = vec![0f64; dims];
    for c in clips {
        for row in c.features.values.chunks_exact(dims) {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += *v as f64;
            }
        }
    }
    for m in &mut mean {
        *m /= frames as f64;
    }
    let mut var = vec![0f64; dims];
    for c in clips {
        for row in c.features.values.chunks_exact(dims) {
            for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
                let d = *v as f64 - m;
                *s += d * d;
            }
        }
    }
    let mut groups = Vec::new();
    let mut columns = Vec::new();
    let mut start = 0;
    for (name, cols) in groups_layout {
        let end = start + cols.len();
        let group_var =
            var[start..end].iter().sum::<f64>() / ((end - start).max(1) * frames) as f64;
        let std = group_var.sqrt() as f32;
        let weight = fc.weights.get(name);
        groups.push(FeatureGroup {
            name: name.to_string(),
            start,
            end,
            folded_weight: if weight > 0.0 { weight } else { 1.0 },
            scale: if std > 1e-6 { std } else { 1.0 },
            default_multiplier: if weight > 0.0 { 1.0 } else { 0.0 },
        });
        columns.extend(cols.iter().cloned());
        start = end;
    }
    let mut dim_factor = vec![0f32; dims];
    for g in &groups {
        for f in &mut dim_factor[g.start..g.end] {
            *f = g.folded_weight / g.scale;
        }
    }
    let mean32: Vec<f32> = mean.iter().map(|m| *m as f32).collect();

    Normalisation {
        groups,
        columns,
        mean: mean32,
        factor: dim_factor,
    }
}

/// The file being written, and the size of every section written so far.
struct Sink<W: std::io::Write + std::io::Seek> {
    out: DatabaseWriter<W>,
    sizes: Vec<(SectionKind, usize)>,
}

impl<W: std::io::Write + std::io::Seek> Sink<W> {
    fn section(&mut self, kind: SectionKind, bytes: &[u8]) -> std::io::Result<()> {
        self.sizes.push((kind, bytes.len()));
        self.out.section(kind, bytes)
    }
}

/// The stored poses of every clip: where each clip's are, and their largest joint error.
struct Poses {
    spans: Vec<(usize, usize)>,
    max_error: f32,
}

/// Streams the `Poses` section clip by clip, each clip's encoded poses taken (dropped once
/// written).
fn write_poses<W: std::io::Write + std::io::Seek>(
    sink: &mut Sink<W>,
    clips: &mut [Prepared],
    skeleton_of: &[usize],
    skeleton_infos: &[SkeletonInfo],
) -> std::io::Result<Poses> {
    let translated: Vec<Vec<usize>> = skeleton_infos
        .iter()
        .map(|s| s.translated_joints().collect())
        .collect();
    let mut spans = Vec::with_capacity(clips.len());
    let mut max_error = 0.0f32;
    let mut total = 0usize;
    sink.out.begin(SectionKind::Poses)?;
    for (c, &s) in clips.iter_mut().zip(skeleton_of) {
        let poses = std::mem::take(&mut c.poses);
        let bytes = pose_bytes(&poses, c.frames, &c.clip.clip.skeleton, &translated[s]);
        drop(poses);
        sink.out.write(&bytes)?;
        spans.push((total, bytes.len()));
        total += bytes.len();
        max_error = max_error.max(c.max_pose_error);
    }
    sink.out.end()?;
    sink.sizes.push((SectionKind::Poses, total));
    Ok(Poses { spans, max_error })
}

/// Every per-frame column, in frame order, with the clip and stride records.
struct Columns {
    features: Vec<f32>,
    flags: Vec<u32>,
    frame_tags: Vec<u64>,
    stop: Vec<f32>,
    speed: Vec<f32>,
    root: Vec<f32>,
    traj: Vec<u32>,
    clip_records: Vec<ClipRecord>,
    stride_records: Vec<StrideRecord>,
    clip_names: Vec<String>,
}

/// Lays every clip's per-frame quantities out as columns.
#[allow(clippy::too_many_arguments)]
fn columns(
    clips: &mut [Prepared],
    config: &BakeConfig,
    norm: &Normalisation,
    tags: &[String],
    poses: &Poses,
    skeleton_of: &[usize],
    (legs, dims, padded, strides): (usize, usize, usize, usize),
) -> Columns {
    let (mean32, dim_factor) = (&norm.mean, &norm.factor);
    let tag_mask = |names: &[String]| -> u64 {
        names
            .iter()
            .filter_map(|t| tags.iter().position(|x| x == t))
            .fold(0u64, |m, i| m | (1 << i))
    };
    let frame_tag_masks = FRAME_TAGS.map(|t| tag_mask(&[t.to_string()]));
    let mut features = vec![0f32; dims * padded];
    let mut flags = vec![0u32; padded];
    let mut frame_tags = vec![0u64; padded];
    let mut stop = vec![0f32; padded];
    let mut speed = vec![0f32; padded];
    let mut root = vec![0f32; RootColumn::ALL.len() * padded];
    let mut traj = vec![0u32; TRAJECTORY_COLUMNS * legs * padded];
    let mut clip_records = Vec::with_capacity(clips.len());
    let mut stride_records: Vec<StrideRecord> = Vec::with_capacity(strides);
    let mut clip_names = Vec::with_capacity(clips.len());
    let mut first = 0usize;
    for (ci, c) in clips.iter_mut().enumerate() {
        // The clip's features and trajectories are dropped once laid out.
        let cf = std::mem::take(&mut c.features);
        let analysis = std::mem::take(&mut c.analysis);
        let c = &*c;
        let n = c.frames;
        let lead = (config.features.entry_lead * c.clip.clip.fps() as f32).ceil() as usize;
        for f in 0..n {
            let g = first + f;
            let row = &cf.values[f * dims..(f + 1) * dims];
            for d in 0..dims {
                features[d * padded + g] = (row[d] - mean32[d]) * dim_factor[d];
            }
            flags[g] = cf.flags[f] | if c.mirrored { frame_flags::MIRRORED } else { 0 };
            if c.frame_tags[f] == 0
                && c.frame_tags[f..(f + lead + 1).min(n)]
                    .iter()
                    .any(|&t| t != 0)
            {
                // Untagged frames just before tagged ones (an obstacle, a jump) are not
                // entered: the clip would have to be left again at once.
                flags[g] &= !frame_flags::TRANSITION_ALLOWED;
            }
            frame_tags[g] = frame_tag_masks
                .iter()
                .enumerate()
                .filter(|(i, _)| c.frame_tags[f] >> i & 1 != 0)
                .fold(tag_mask(&c.tags), |m, (_, b)| m | b);
            stop[g] = cf.stop_distance[f];
            speed[g] = cf.speed[f];
            let rm = &c.clip.root_motion;
            let mut put_root = |col: RootColumn, v: f32| root[col as usize * padded + g] = v;
            put_root(RootColumn::X, rm.position[f].x);
            put_root(RootColumn::Z, rm.position[f].z);
            put_root(RootColumn::Yaw, rm.yaw[f]);
            put_root(RootColumn::Distance, rm.distance[f]);
        }
        let first_stride = stride_records.len();
        for leg in 0..legs {
            let mut put = |col: usize, f: usize, word: u32| {
                traj[(col * legs + leg) * padded + first + f] = word;
            };
            for f in 0..n {
                let s = analysis.trajectories.sample(leg, f);
                let si = analysis.trajectories.stride_of(leg, f) + first_stride;
                put(
                    TrajectoryColumn::Progression as usize,
                    f,
                    s.progression.to_bits(),
                );
                put(TrajectoryColumn::OffsetX as usize, f, s.offset.x.to_bits());
                put(TrajectoryColumn::OffsetY as usize, f, s.offset.y.to_bits());
                put(TrajectoryColumn::OffsetZ as usize, f, s.offset.z.to_bits());
                put(
                    TrajectoryColumn::Rotation as usize,
                    f,
                    s.rotation_offset.to_bits(),
                );
                put(TRAJECTORY_STRIDE, f, si as u32);
                put(TRAJECTORY_FLAGS, f, s.flags as u32);
            }
        }
        let st = &analysis.strides;
        let fs4 = |p: Vec3, yaw: f32| [p.x, p.y, p.z, yaw].map(F32::new);
        for i in 0..st.len() {
            stride_records.push(StrideRecord {
                foot: U32::new(st.foot[i] as u32),
                flags: U32::new(st.flags[i] as u32),
                start: I32::new(st.start[i] + first as i32),
                end: I32::new(st.end[i] + first as i32),
                prev: fs4(st.prev[i].position, st.prev[i].yaw),
                next: fs4(st.next[i].position, st.next[i].yaw),
                end_offset: fs4(st.end_offset[i].position, st.end_offset[i].yaw),
                events: [st.lift[i], st.off[i], st.strike[i], st.land[i]]
                    .map(|e| F32::new(e + first as f32)),
                length: F32::new(st.length[i]),
                duration: F32::new(st.duration[i]),
                reserved: [0; 8],
            });
        }
        let (pose_offset, pose_length) = poses.spans[ci];
        clip_records.push(ClipRecord {
            first_frame: U32::new(first as u32),
            frames: U32::new(n as u32),
            fps: F32::new(c.clip.clip.fps() as f32),
            skeleton: U32::new(skeleton_of[ci] as u32),
            flags: U32::new(
                if analysis.looping.is_some() {
                    clip_flags::LOOPING
                } else {
                    0
                } | if c.mirrored { clip_flags::MIRRORED } else { 0 },
            ),
            name: U32::new(ci as u32),
            first_stride: U32::new(first_stride as u32),
            strides: U32::new(st.len() as u32),
            pose_offset: U64::new(pose_offset as u64),
            pose_length: U64::new(pose_length as u64),
            tags: U64::new(tag_mask(&c.tags)),
            reserved: [0; 8],
        });
        clip_names.push(c.clip.clip.name.clone());
        first += n;
    }
    Columns {
        features,
        flags,
        frame_tags,
        stop,
        speed,
        root,
        traj,
        clip_records,
        stride_records,
        clip_names,
    }
}

fn write_database<W: std::io::Write + std::io::Seek>(
    clips: &mut [Prepared],
    config: &BakeConfig,
    out: W,
) -> std::result::Result<BakeReport, WriteError> {
    let leg_names = leg_names(clips)?;
    let legs = leg_names.len();
    let fc = &config.features;
    let groups_layout = layout(fc, &leg_names);
    let dims: usize = groups_layout.iter().map(|(_, c)| c.len()).sum();
    debug_assert!(clips.iter().all(|c| c.features.dims == dims));
    let frames: usize = clips.iter().map(|c| c.frames).sum();
    if frames == 0 {
        return Err(Error::InvalidArgument("the inputs have no frames".into()).into());
    }
    if frames > u32::MAX as usize / 2 {
        return Err(
            Error::Unsupported(format!("{frames} frames is too many for one database")).into(),
        );
    }
    let padded = align_up(frames, BLOCK);
    let (skeleton_of, skeleton_infos) = skeletons(clips, config.allow_mixed_skeletons)?;
    let tags = tag_names(clips);
    let norm = normalisation(clips, &groups_layout, fc, dims, frames);
    let strides: usize = clips.iter().map(|c| c.analysis.strides.len()).sum();
    let mut sink = Sink {
        out: DatabaseWriter::new(
            out,
            Counts {
                frames,
                padded,
                dims,
                clips: clips.len(),
                strides,
                legs,
                // Filled by the index's own sections; the header does not hold them.
                pca_dims: 0,
                box_sets: 0,
            },
        )?,
        sizes: Vec::new(),
    };
    let poses = write_poses(&mut sink, clips, &skeleton_of, &skeleton_infos)?;
    let cols = columns(
        clips,
        config,
        &norm,
        &tags,
        &poses,
        &skeleton_of,
        (legs, dims, padded, strides),
    );
    if !cols.flags[..frames]
        .iter()
        .any(|f| f & frame_flags::TRANSITION_ALLOWED != 0)
    {
        // A database no search can ever pick a frame from.
        return Err(Error::InvalidArgument(format!(
            "no frame of the {} clips may be entered by a search (a foot planted, more than \
             features.end_zone + features.entry_lead = {} s before a one-shot clip's end, \
             away from tagged frames): shorten them or bake longer clips",
            clips.len(),
            config.features.end_zone + config.features.entry_lead
        ))
        .into());
    }
    // Each column is dropped once written (and the features once indexed).
    sink.section(SectionKind::Root, cols.root.as_bytes())?;
    drop(cols.root);
    sink.section(SectionKind::Trajectories, cols.traj.as_bytes())?;
    drop(cols.traj);
    sink.section(SectionKind::Clips, cols.clip_records.as_bytes())?;
    sink.section(SectionKind::Strides, cols.stride_records.as_bytes())?;

    let schema = Schema {
        columns: norm.columns,
        groups: norm.groups,
        mean: norm.mean,
        distances: fc.distances.clone(),
        times: fc.times.clone(),
        legs: leg_names,
        tags,
        clip_names: cols.clip_names,
        skeletons: skeleton_infos,
        poses: PoseInfo {
            rotation_encoding: "i16x4".into(),
            max_position_error: poses.max_error,
        },
        end_zone: fc.end_zone,
        stop_speed: fc.stop_speed,
    };
    let schema_json = serde_json::to_vec(&schema).expect("schema serialises");
    sink.section(SectionKind::Schema, &schema_json)?;

    // The search index, from the frame-order columns; then those columns themselves.
    let multipliers = schema.default_multipliers();
    let spread = schema.dim_spread();
    let index = build(
        &IndexInput {
            frames,
            padded,
            dims,
            features: &cols.features,
            flags: &cols.flags,
            tags: &cols.frame_tags,
            stop: &cols.stop,
            speed: &cols.speed,
            multipliers: &multipliers,
            spread: &spread,
            box_sets: &standard_box_sets(&cols.flags[..frames]),
        },
        Layout::KdTree,
    );
    drop(cols.features);
    for (kind, bytes) in index.sections() {
        sink.section(kind, bytes)?;
    }
    drop(index);
    sink.section(SectionKind::FrameFlags, cols.flags.as_bytes())?;
    sink.section(SectionKind::FrameTags, cols.frame_tags.as_bytes())?;
    sink.section(SectionKind::StopDistance, cols.stop.as_bytes())?;
    sink.section(SectionKind::Speed, cols.speed.as_bytes())?;
    let Sink { out, mut sizes } = sink;
    let (_, bytes) = out.finish()?;
    sizes.sort_by_key(|(k, _)| *k);
    Ok(BakeReport {
        clips: cols.clip_records.len(),
        frames,
        dims,
        bytes: bytes as usize,
        sections: sizes
            .iter()
            .map(|(k, n)| (k.name().to_string(), *n))
            .collect(),
        max_pose_error: poses.max_error,
    })
}
