//! Importing a clip: parse, find the legs, convert to metres, extract root motion.

use std::path::{Path, PathBuf};

use crate::anim::{Clip, PoseColumns, Rig, RootMotion};
use crate::error::Result;
use crate::offline::bvh::{parse_bvh, parse_bvh_file};
use crate::offline::in_place::{
    InPlace, reconstruct_root_motion, reconstruct_root_motion_low, refine_root_motion,
    walks_on_the_spot,
};
use crate::offline::rig_detect::{LegChain, build_rig, detect_legs, find_rig_file, read_rig_file};
use crate::offline::root_motion::{RootMotionOptions, extract_root_motion};
use crate::offline::units::{
    BIPED_STANDING_HEIGHT, QUADRUPED_STANDING_HEIGHT, Unit, guess_unit_among, standing_height,
};

/// How to import a clip.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Metres per file unit. `None` guesses from the standing height (see
    /// [`crate::offline::units`]).
    pub scale_to_metres: Option<f32>,
    /// A rig file to use instead of name-based leg detection. `None` looks for one beside
    /// the clip, then detects.
    pub rig_file: Option<PathBuf>,
    /// Root-motion extraction settings.
    pub root_motion: RootMotionOptions,
    /// Frames per second to sample keyframed animations at (glTF). `None`: their keyframe
    /// rate.
    pub sample_fps: Option<f32>,
    /// Give a clip that walks on the spot the root motion of its planted feet (see
    /// [`crate::offline::in_place`]). On by default.
    pub reconstruct_in_place: bool,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            scale_to_metres: None,
            rig_file: None,
            root_motion: RootMotionOptions::default(),
            sample_fps: None,
            reconstruct_in_place: true,
        }
    }
}

/// How the unit was chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum UnitSource {
    /// Given by the caller.
    Explicit,
    /// Guessed from the standing height.
    Guessed {
        /// The unit guessed.
        unit: Unit,
    },
}

/// A clip ready for analysis: in metres, with its legs and root motion.
#[derive(Debug, Clone)]
pub struct ImportedClip {
    /// The clip, in metres.
    pub clip: Clip,
    /// Model-space poses (metres).
    pub model: PoseColumns,
    /// Metres per file unit.
    pub scale_to_metres: f32,
    /// How the scale was chosen.
    pub unit_source: UnitSource,
    /// Standing height in metres (median vertical extent of the joints).
    pub standing_height: f32,
    /// The legs.
    pub rig: Rig,
    /// The simulation bone.
    pub root_motion: RootMotion,
    /// The rig file used, if any.
    pub rig_file: Option<PathBuf>,
    /// The root motion reconstructed from the planted feet, when the clip walks on the
    /// spot (see [`crate::offline::in_place`]).
    pub in_place: Option<InPlace>,
}

impl ImportedClip {
    /// Drops the last frame (a closed loop's repeat of its first): the clip's poses, its
    /// model-space poses and its root motion.
    pub fn drop_last_frame(&mut self) {
        let n = self.clip.frames();
        if n < 2 {
            return;
        }
        self.clip.local = self.clip.local.slice_frames(0, n - 1);
        if self.model.frames() == n {
            self.model = self.model.slice_frames(0, n - 1);
        }
        let rm = &mut self.root_motion;
        rm.position.truncate(n - 1);
        rm.yaw.truncate(n - 1);
        rm.distance.truncate(n - 1);
    }
}

/// Imports a BVH file.
pub fn import_bvh(path: &Path, options: &ImportOptions) -> Result<ImportedClip> {
    let clip = parse_bvh_file(path)?;
    let rig_file = options.rig_file.clone().or_else(|| find_rig_file(path));
    import_clip(clip, &path.display().to_string(), rig_file, options)
}

/// Imports every clip of a motion file: a BVH file's one clip, or every animation of a
/// glTF file (`.glb`, `.gltf`; see [`crate::offline::gltf`]).
pub fn import_file(path: &Path, options: &ImportOptions) -> Result<Vec<ImportedClip>> {
    if crate::offline::gltf::is_gltf(path) {
        crate::offline::gltf::import_gltf(path, options)
    } else {
        Ok(vec![import_bvh(path, options)?])
    }
}

/// Imports the clips a command-line argument names: a BVH file, every animation of a glTF
/// file, or one of them as `FILE.glb#Animation` (the clip's own name).
pub fn import_named(spec: &Path, options: &ImportOptions) -> Result<Vec<ImportedClip>> {
    let (file, Some(animation)) = split_animation(spec) else {
        return import_file(spec, options);
    };
    let file = file.as_path();
    let clips = import_file(file, options)?;
    let names: Vec<String> = clips
        .iter()
        .map(|c| c.clip.name.rsplit('#').next().unwrap_or("").to_string())
        .collect();
    match names.iter().position(|n| *n == animation) {
        Some(i) => Ok(vec![clips.into_iter().nth(i).expect("index in range")]),
        None => Err(crate::Error::InvalidArgument(format!(
            "{}: no animation {animation:?}; it has {}",
            file.display(),
            names.join(", ")
        ))),
    }
}

/// Splits `FILE.glb#Animation` (a glTF file that exists, and the name of one of its
/// animations) into the file and the name; anything else is the file itself.
pub fn split_animation(spec: &Path) -> (PathBuf, Option<String>) {
    if !spec.exists() {
        let text = spec.to_string_lossy();
        if let Some((file, animation)) = text.rsplit_once('#') {
            let file = Path::new(file);
            if crate::offline::gltf::is_gltf(file) && file.is_file() {
                return (file.to_path_buf(), Some(animation.to_string()));
            }
        }
    }
    (spec.to_path_buf(), None)
}

/// Imports BVH text (no rig file lookup beyond `options.rig_file`).
pub fn import_bvh_str(text: &str, name: &str, options: &ImportOptions) -> Result<ImportedClip> {
    let mut clip = parse_bvh(text, name)?;
    clip.name = name.to_string();
    import_clip(clip, name, options.rig_file.clone(), options)
}

/// Imports a parsed clip whose lengths are still in file units.
pub fn import_clip(
    clip: Clip,
    source: &str,
    rig_file: Option<PathBuf>,
    options: &ImportOptions,
) -> Result<ImportedClip> {
    import_clip_among(clip, source, rig_file, options, &Unit::ALL)
}

/// [`import_clip`], guessing the unit (when not given) among `units`.
pub fn import_clip_among(
    mut clip: Clip,
    source: &str,
    rig_file: Option<PathBuf>,
    options: &ImportOptions,
    units: &[Unit],
) -> Result<ImportedClip> {
    let model_file_units = clip.model_poses();
    let height_file_units = standing_height(&model_file_units);
    let chains: Vec<LegChain> = match &rig_file {
        Some(p) => read_rig_file(p, &clip.skeleton)?,
        None => detect_legs(&clip.skeleton, &model_file_units, height_file_units, source)?,
    };
    let quadruped = chains.iter().any(|c| c.kind == crate::anim::LegKind::Front);
    let (scale, unit_source) = match options.scale_to_metres {
        Some(s) => (s, UnitSource::Explicit),
        None => {
            let expected = if quadruped {
                QUADRUPED_STANDING_HEIGHT
            } else {
                BIPED_STANDING_HEIGHT
            };
            let unit = guess_unit_among(height_file_units, expected, units);
            (unit.to_metres(), UnitSource::Guessed { unit })
        }
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(crate::Error::InvalidArgument(format!(
            "scale_to_metres must be positive, got {scale}"
        )));
    }
    clip.scale(scale);
    // The model poses scale with the lengths (their rotations do not change): no second
    // forward-kinematics pass, and no second copy of them held.
    let mut model = model_file_units;
    model.scale_translations(scale);
    let on_the_spot = options.reconstruct_in_place
        && clip
            .skeleton
            .joints
            .first()
            .is_some_and(|j| j.parent.is_none())
        && walks_on_the_spot(&model, &chains);
    // (Kept to start again from, should the first reconstruction give a foot no plant.)
    let original = on_the_spot.then(|| (clip.clone(), model.clone()));
    let in_place = on_the_spot.then(|| reconstruct_root_motion(&mut clip, &mut model, &chains));
    let rig = build_rig(&clip, &model, &chains);
    let root_motion = extract_root_motion(&model, &rig, clip.frame_time, &options.root_motion);
    let mut imported = ImportedClip {
        clip,
        model,
        scale_to_metres: scale,
        unit_source,
        standing_height: height_file_units * scale,
        rig,
        root_motion,
        rig_file,
        in_place,
    };
    if let Some((clip, model)) = original {
        // The first reconstruction guesses the plants from the ankles' heights; where the
        // stride analysis then finds no plant for some foot (a run's high flights), it is
        // made again from the ankles' lowest frames only.
        let analyse = |c: &ImportedClip| crate::offline::strides::analyse(c, &Default::default());
        // The rig and root motion of the clip's new root motion.
        let rebuild = |c: &mut ImportedClip| {
            c.rig = build_rig(&c.clip, &c.model, &chains);
            c.root_motion =
                extract_root_motion(&c.model, &c.rig, c.clip.frame_time, &options.root_motion);
        };
        let mut a = analyse(&imported);
        if a.plants.iter().any(Vec::is_empty) {
            let (mut clip, mut model) = (clip, model);
            imported.in_place = Some(reconstruct_root_motion_low(&mut clip, &mut model, &chains));
            (imported.clip, imported.model) = (clip, model);
            rebuild(&mut imported);
            a = analyse(&imported);
        }
        // The stride analysis finds the plants on the footbases, and the root motion is
        // corrected to keep those still (a few passes: the plants it finds move with the
        // motion).
        for pass in 0..REFINE_PASSES {
            if pass > 0 {
                a = analyse(&imported);
            }
            let footbase: Vec<Vec<glam::Vec3>> = a.footbase.drain(..).map(|t| t.position).collect();
            let worst = refine_root_motion(&mut imported.clip, &a.plants, &footbase);
            imported.model = imported.clip.model_poses();
            rebuild(&mut imported);
            if worst < 1e-4 {
                break;
            }
        }
        let rm = &imported.root_motion;
        let duration = (rm.frames().max(2) - 1) as f64 * rm.frame_time;
        if let Some(ip) = imported.in_place.as_mut() {
            ip.distance = rm.path_length();
            ip.speed = (rm.path_length() as f64 / duration) as f32;
        }
    }
    Ok(imported)
}

/// Passes of [`refine_root_motion`] over a clip that walks on the spot.
const REFINE_PASSES: usize = 3;
