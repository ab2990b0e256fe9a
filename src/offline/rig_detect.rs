//! Finding the legs of a skeleton: from joint names first, geometry second, or from a rig
//! file that overrides both.
//!
//! **Names.** Joint names are split into words (`LeftUpLeg` → left, up, leg;
//! `UpperLeg_L` → upper, leg, l; `lHip` → l, hip; `mixamorig:LeftFoot` → left, foot) and
//! each joint gets a side (left/l, right/r) and a role: foot/ankle, toe/ball, hand/wrist and
//! the upper and middle limb joints. Every convention of the corpus reads this way (Bandai,
//! LAFAN1, CMU, GAMES-105, MANN) and so do Mixamo and most others.
//!
//! **Chains.** From each foot (ankle) joint the chain runs up two bones, skipping
//! zero-length helper joints (CMU's `LHipJoint`): ankle → knee → hip. Hands make chains the
//! same way (wrist → elbow → shoulder joint).
//!
//! **Geometry.** A hand chain is a leg only if it stands on the ground: its lowest point's
//! median height over the clip is below 30 % of the standing height (a dog's front paws
//! measure under 10 %, a human's hands about 60 %). A skeleton with front legs is a
//! quadruped; its foot chains are hind legs.
//!
//! **Sole points** come from the clip itself: in the frame where the foot is lowest and
//! flattest, the heel point is the ankle projected onto the ground (y = 0) and the toe point
//! is the toe tip (the toe's end site when it has length, else the toe joint) projected the
//! same way; each is stored in its bone's space. Feet without a toe joint (paws) have one
//! contact point: the end site of the foot bone, projected.
//!
//! **Rig files** (`<clip>.rig.toml` or `.rig.json` beside the clip, `rig.toml` in its
//! folder, or an explicit path) list the legs for skeletons that names do not explain:
//!
//! ```toml
//! [[leg]]
//! name = "left"                                    # any name
//! side = "left"                                    # optional: from the name if omitted
//! kind = "leg"                                     # leg | front | hind (default leg)
//! chain = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToe"]  # hip, knee, ankle[, toe]
//! heel = { joint = "LeftFoot", offset = [0.0, -0.08, 0.0] } # optional, metres, bone space
//! toe = { joint = "LeftToe", offset = [0.0, -0.02, 0.0] }   # optional
//! ```

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::anim::rig::{Leg, LegKind, Rig, Side, SolePoint};
use crate::anim::{Clip, PoseColumns, Skeleton};
use crate::error::{Error, Result};

/// The joints of one leg, before sole points are known.
#[derive(Debug, Clone, PartialEq)]
pub struct LegChain {
    /// Leg name.
    pub name: String,
    /// Side of the body.
    pub side: Side,
    /// Front, hind or plain leg.
    pub kind: LegKind,
    /// Hip (upper) joint.
    pub hip: usize,
    /// Knee (middle) joint.
    pub knee: usize,
    /// Ankle (end) joint.
    pub ankle: usize,
    /// Toe joint, if any.
    pub toe: Option<usize>,
    /// Sole points given explicitly (rig files), metres.
    pub heel: Option<SolePoint>,
    /// Front sole point given explicitly.
    pub toe_tip: Option<SolePoint>,
}

/// Splits a joint name into lower-case words (namespace prefixes such as `mixamorig:` are
/// dropped).
pub fn name_words(name: &str) -> Vec<String> {
    let base = name.rsplit(':').next().unwrap_or(name);
    let chars: Vec<char> = base.chars().collect();
    let mut words = Vec::new();
    let mut cur = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if !c.is_alphanumeric() {
            if !cur.is_empty() {
                words.push(std::mem::take(&mut cur));
            }
            continue;
        }
        let prev = i.checked_sub(1).map(|p| chars[p]);
        let next = chars.get(i + 1).copied();
        let boundary = match prev {
            Some(p) if p.is_alphanumeric() => {
                (c.is_uppercase() && (p.is_lowercase() || p.is_ascii_digit()))
                    || (c.is_uppercase()
                        && p.is_uppercase()
                        && next.is_some_and(|n| n.is_lowercase()))
                    || (c.is_ascii_digit() != p.is_ascii_digit())
            }
            _ => false,
        };
        if boundary && !cur.is_empty() {
            words.push(std::mem::take(&mut cur));
        }
        cur.extend(c.to_lowercase());
    }
    if !cur.is_empty() {
        words.push(cur);
    }
    words.retain(|w| w != "mixamorig");
    words
}

/// What a joint is, as far as legs are concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Ankle,
    Toe,
    Hand,
    Other,
}

fn side_and_role(name: &str) -> (Option<Side>, Role) {
    let mut side = None;
    let words: Vec<String> = name_words(name)
        .into_iter()
        .filter(|w| match w.as_str() {
            "l" | "left" => {
                side = Some(Side::Left);
                false
            }
            "r" | "right" => {
                side = Some(Side::Right);
                false
            }
            "joint" | "jnt" | "bone" | "bn" | "def" => false,
            _ => !w.chars().all(|c| c.is_ascii_digit()),
        })
        .collect();
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    let role = if w.iter().any(|x| x.starts_with("toe") || *x == "ball") {
        Role::Toe
    } else if matches!(w.as_slice(), ["foot"] | ["ankle"]) {
        Role::Ankle
    } else if matches!(w.as_slice(), ["hand"] | ["wrist"]) {
        Role::Hand
    } else {
        Role::Other
    };
    (side, role)
}

/// The nearest ancestor of `j` at a non-zero distance from it (skips coincident helpers).
fn bone_parent(skel: &Skeleton, j: usize) -> Option<usize> {
    let mut c = j;
    loop {
        let p = skel.parent(c)?;
        if skel.joints[c].offset.length() > 1e-6 {
            return Some(p);
        }
        c = p;
    }
}

/// The lowest fixed point of a limb end: its longest end site, or the joint itself.
fn limb_tip(skel: &Skeleton, j: usize) -> Vec3 {
    skel.end_sites_of(j)
        .map(|e| e.offset)
        .max_by(|a, b| a.length().total_cmp(&b.length()))
        .unwrap_or(Vec3::ZERO)
}

fn median_height(model: &PoseColumns, joint: usize, local: Vec3) -> f32 {
    let n = model.frames();
    if n == 0 {
        return 0.0;
    }
    let step = n.div_ceil(64).max(1);
    let mut ys: Vec<f32> = (0..n)
        .step_by(step)
        .map(|f| model.transform_point(joint, f, local).y)
        .collect();
    ys.sort_by(f32::total_cmp);
    ys[ys.len() / 2]
}

/// Frames where the foot of chain `c` stands flat and still: its ankle and front point
/// (toe joint, or the paw) both slower than a quarter of the leg's length per second.
/// Calibration poses (a T-pose first frame) are never among them: the foot is in the air.
fn flat_frames(model: &PoseColumns, frame_time: f32, c: &LegChain) -> Vec<usize> {
    let frames = model.frames();
    if frames < 2 {
        return Vec::new();
    }
    let leg = (model.translation(c.knee, 0) - model.translation(c.hip, 0)).length()
        + (model.translation(c.ankle, 0) - model.translation(c.knee, 0)).length();
    let front = c.toe.unwrap_or(c.ankle);
    let speed = |j: usize, f: usize| {
        let (a, b) = (f.saturating_sub(1), (f + 1).min(frames - 1));
        (model.translation(j, b) - model.translation(j, a)).length()
            / ((b - a).max(1) as f32 * frame_time)
    };
    let slow = 0.25 * leg;
    (0..frames)
        .filter(|&f| speed(c.ankle, f) < slow && speed(front, f) < slow)
        .collect()
}

/// The calibration of one sole point: the frames it is measured on and how far below the
/// point the sole lies there.
struct SoleCalibration {
    joint: usize,
    local: Vec3,
    /// The frames the foot stands flat on the floor; empty: none found.
    frames: Vec<usize>,
    /// The point's median height above the floor over `frames`, metres.
    depth: f32,
    /// Without flat frames: the foot's lowest frame (the point is dropped to y = 0 there).
    lowest: usize,
}

/// Measures a sole point below `local` on `joint` (a point of the foot: the toe tip, the
/// paw, or the ankle for the heel). The floor is y = 0, or lower where the feet go below it
/// (the 5th percentile of the front point's height over the frames the foot stands flat:
/// the toe joint or the paw, the point itself when `front`); the frames are the flat ones
/// on that floor (not on a box or a step) with the whole foot down. `flat` are the leg's
/// [`flat_frames`].
fn calibrate_sole(
    model: &PoseColumns,
    flat: &[usize],
    c: &LegChain,
    joint: usize,
    local: Vec3,
    front: bool,
) -> SoleCalibration {
    let (front_joint, front_local) = if front {
        (joint, local)
    } else {
        (c.toe.unwrap_or(c.ankle), Vec3::ZERO)
    };
    let front_y = |f: usize| model.transform_point(front_joint, f, front_local).y;
    let lowest = (0..model.frames())
        .min_by(|&a, &b| front_y(a).total_cmp(&front_y(b)))
        .unwrap_or(0);
    let none = SoleCalibration {
        joint,
        local,
        frames: Vec::new(),
        depth: 0.0,
        lowest,
    };
    if flat.len() < 3 {
        return none;
    }
    let mut heights: Vec<f32> = flat.iter().map(|&f| front_y(f)).collect();
    heights.sort_by(f32::total_cmp);
    let low_front = heights[heights.len() / 20];
    let floor = low_front.min(0.0);
    let on_floor: Vec<usize> = flat
        .iter()
        .copied()
        .filter(|&f| front_y(f) < low_front + FLOOR_BAND)
        .collect();
    // The ankle near its lowest too: not rolling onto the heel or the toe.
    let mut ankle: Vec<f32> = on_floor
        .iter()
        .map(|&f| model.translation(c.ankle, f).y)
        .collect();
    ankle.sort_by(f32::total_cmp);
    let low = ankle.get(ankle.len() / 10).copied().unwrap_or(0.0) + ANKLE_BAND;
    let frames: Vec<usize> = on_floor
        .into_iter()
        .filter(|&f| model.translation(c.ankle, f).y <= low)
        .collect();
    if frames.is_empty() {
        return none;
    }
    let mut depths: Vec<f32> = frames
        .iter()
        .map(|&f| model.transform_point(joint, f, local).y - floor)
        .collect();
    depths.sort_by(f32::total_cmp);
    let depth = depths[depths.len() / 2];
    SoleCalibration {
        frames,
        depth,
        ..none
    }
}

impl SoleCalibration {
    /// The sole point's offset in its joint's frame: the point dropped vertically by
    /// `depth`, over the calibration frames (median).
    fn offset(&self, model: &PoseColumns, depth: f32) -> Vec3 {
        if model.frames() == 0 {
            return Vec3::ZERO;
        }
        let drop = |f: usize, y: f32| -> Vec3 {
            let p = model.transform_point(self.joint, f, self.local);
            model.rotation(self.joint, f).inverse()
                * (Vec3::new(p.x, y, p.z) - model.translation(self.joint, f))
        };
        if self.frames.is_empty() {
            return drop(self.lowest, 0.0);
        }
        // The median of each component: the exactly flat frames win over those rolling a
        // little onto the heel or the toe.
        let offsets: Vec<Vec3> = self
            .frames
            .iter()
            .map(|&f| {
                drop(
                    f,
                    model.transform_point(self.joint, f, self.local).y - depth,
                )
            })
            .collect();
        let median = |c: usize| {
            let mut v: Vec<f32> = offsets.iter().map(|o| o[c]).collect();
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        Vec3::new(median(0), median(1), median(2))
    }
}

/// Per leg, the depths of its two sole points (heel, toe) made the same for a left and a
/// right leg of the same kind (their mean): a body's feet are alike, and a tilted or uneven
/// capture floor must not make them differ.
fn symmetric_depths(chains: &[LegChain], cal: &[[SoleCalibration; 2]]) -> Vec<[f32; 2]> {
    (0..chains.len())
        .map(|i| {
            let partner = (0..chains.len()).find(|&k| {
                k != i && chains[k].kind == chains[i].kind && chains[k].side != chains[i].side
            });
            std::array::from_fn(|p| match partner {
                Some(k) if !cal[i][p].frames.is_empty() && !cal[k][p].frames.is_empty() => {
                    0.5 * (cal[i][p].depth + cal[k][p].depth)
                }
                _ => cal[i][p].depth,
            })
        })
        .collect()
}

/// How far above the floor a flat foot's front point may be for the frame to calibrate the
/// sole points, metres.
const FLOOR_BAND: f32 = 0.03;

/// How far above its lowest (10th percentile) a flat foot's ankle may be for the frame to
/// calibrate the sole points, metres.
const ANKLE_BAND: f32 = 0.005;

/// Finds the legs of `skel` from joint names and the clip's geometry (`model` in file
/// units, `standing_height` in the same units). `source` names the file in errors.
pub fn detect_legs(
    skel: &Skeleton,
    model: &PoseColumns,
    standing_height: f32,
    source: &str,
) -> Result<Vec<LegChain>> {
    let mut feet = Vec::new();
    let mut hands = Vec::new();
    for (j, joint) in skel.joints.iter().enumerate() {
        match side_and_role(&joint.name) {
            (side, Role::Ankle) => feet.push((j, side)),
            (side, Role::Hand) => hands.push((j, side)),
            _ => {}
        }
    }
    let chain_of = |end: usize, side: Option<Side>| -> Option<(usize, usize, usize, Side)> {
        let knee = bone_parent(skel, end)?;
        let hip = bone_parent(skel, knee)?;
        Some((hip, knee, end, side?))
    };
    let mut front = Vec::new();
    for &(h, side) in &hands {
        let tip = limb_tip(skel, h);
        let grounded =
            standing_height > 0.0 && median_height(model, h, tip) < 0.3 * standing_height;
        if grounded && let Some(c) = chain_of(h, side) {
            front.push(c);
        }
    }
    let quadruped = !front.is_empty();
    // A foot that is not under its leg (an IK-controller bone, e.g. `Foot.L` under the
    // root): the chain is the lower leg of its side (named like one, its parent the hip)
    // and the controller as its ankle.
    let lower_leg = |side: Side| -> Option<usize> {
        skel.joints.iter().position(|joint| {
            let words = name_words(&joint.name);
            let w: Vec<&str> = words
                .iter()
                .map(String::as_str)
                .filter(|x| !matches!(*x, "l" | "left" | "r" | "right"))
                .collect();
            side_and_role(&joint.name).0 == Some(side)
                && matches!(
                    w.as_slice(),
                    ["lower", "leg"] | ["shin"] | ["calf"] | ["knee"] | ["leg", "lower"]
                )
        })
    };
    let controller_chain = |f: usize, side: Option<Side>| -> Option<(usize, usize, usize, Side)> {
        let side = side?;
        let knee = lower_leg(side)?;
        let hip = bone_parent(skel, knee)?;
        let mut p = skel.parent(f);
        while let Some(a) = p {
            if a == knee {
                return None;
            }
            p = skel.parent(a);
        }
        Some((hip, knee, f, side))
    };
    let mut chains = Vec::new();
    for &(f, side) in &feet {
        let Some((hip, knee, ankle, side)) = chain_of(f, side)
            .filter(|&(hip, knee, _, side)| {
                // Under a leg, or a controller beside one: then the leg's own joints.
                lower_leg(side).is_none_or(|k| k == knee || bone_parent(skel, k) != Some(hip))
            })
            .or_else(|| controller_chain(f, side))
        else {
            continue;
        };
        let kind = if quadruped {
            LegKind::Hind
        } else {
            LegKind::Leg
        };
        let toe = skel
            .children(ankle)
            .find(|&c| side_and_role(&skel.joints[c].name).1 == Role::Toe);
        chains.push(make_chain(kind, side, hip, knee, ankle, toe));
    }
    if chains.is_empty() {
        return Err(no_legs_error(skel, source));
    }
    for (hip, knee, ankle, side) in front {
        chains.push(make_chain(LegKind::Front, side, hip, knee, ankle, None));
    }
    chains.sort_by_key(|c| (c.kind != LegKind::Front, c.side != Side::Left));
    for w in chains.windows(2) {
        if w[0].name == w[1].name {
            return Err(Error::Rig(format!(
                "{source}: two joints look like the {} foot (`{}` and `{}`); write a rig file \
                 (see `footfall::offline::rig_detect`) saying which chain is which leg",
                w[0].name.replace('_', " "),
                skel.joints[w[0].ankle].name,
                skel.joints[w[1].ankle].name
            )));
        }
    }
    Ok(chains)
}

fn make_chain(
    kind: LegKind,
    side: Side,
    hip: usize,
    knee: usize,
    ankle: usize,
    toe: Option<usize>,
) -> LegChain {
    let side_name = match side {
        Side::Left => "left",
        Side::Right => "right",
    };
    let name = match kind {
        LegKind::Leg => side_name.to_string(),
        LegKind::Front => format!("front_{side_name}"),
        LegKind::Hind => format!("hind_{side_name}"),
    };
    LegChain {
        name,
        side,
        kind,
        hip,
        knee,
        ankle,
        toe,
        heel: None,
        toe_tip: None,
    }
}

fn no_legs_error(skel: &Skeleton, source: &str) -> Error {
    let names: Vec<&str> = skel.joints.iter().map(|j| j.name.as_str()).collect();
    let stem = Path::new(source)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "clip".into());
    Error::Rig(format!(
        "{source}: no legs found: no joint is named like a left or right foot or ankle \
         (joints: {}). Write a rig file `{stem}.rig.toml` beside the clip (or `rig.toml` in its \
         folder, or pass --rig FILE) with one [[leg]] per leg: name, chain = [hip, knee, \
         ankle, toe]; see docs/import.md, \"Rig files\"",
        names.join(", ")
    ))
}

/// Completes leg chains with sole points measured on the clip (in metres, ground at y = 0),
/// unless the chain gives them.
pub fn build_rig(clip: &Clip, model: &PoseColumns, chains: &[LegChain]) -> Rig {
    let skel = &clip.skeleton;
    let ft = clip.frame_time as f32;
    let cal: Vec<[SoleCalibration; 2]> = chains
        .iter()
        .map(|c| {
            // Front contact: toe tip on the toe bone, or the paw on the ankle bone.
            let (front_joint, front_local) = match c.toe {
                Some(t) => {
                    let tip = limb_tip(skel, t);
                    let toe_len = skel.joints[t].offset.length();
                    let local = if tip.length() > 0.2 * toe_len {
                        tip
                    } else {
                        Vec3::ZERO
                    };
                    (t, local)
                }
                None => (c.ankle, limb_tip(skel, c.ankle)),
            };
            let flat = flat_frames(model, ft, c);
            [
                calibrate_sole(model, &flat, c, c.ankle, Vec3::ZERO, false),
                calibrate_sole(model, &flat, c, front_joint, front_local, true),
            ]
        })
        .collect();
    let depths = symmetric_depths(chains, &cal);
    let legs = chains
        .iter()
        .enumerate()
        .map(|(li, c)| {
            let [heel_depth, toe_depth] = depths[li];
            let toe_tip = c.toe_tip.unwrap_or_else(|| SolePoint {
                joint: cal[li][1].joint,
                offset: cal[li][1].offset(model, toe_depth),
            });
            let heel = c.heel.unwrap_or_else(|| match c.toe {
                Some(_) => SolePoint {
                    joint: c.ankle,
                    offset: cal[li][0].offset(model, heel_depth),
                },
                _ => toe_tip,
            });
            let frames = &cal[li][0].frames;
            let calibration_frames = if c.heel.is_some() || c.toe_tip.is_some() {
                0
            } else {
                frames.len().min(cal[li][1].frames.len())
            };
            // Heel to toe with the foot flat (or at its lowest frame).
            let mut lengths: Vec<f32> = if frames.is_empty() {
                vec![cal[li][0].lowest]
            } else {
                frames.clone()
            }
            .into_iter()
            .filter(|&f| f < model.frames())
            .map(|f| {
                let d = toe_tip.position(model, f) - heel.position(model, f);
                Vec3::new(d.x, 0.0, d.z).length()
            })
            .collect();
            lengths.sort_by(f32::total_cmp);
            let foot_length = lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
            Leg {
                name: c.name.clone(),
                side: c.side,
                kind: c.kind,
                hip: c.hip,
                knee: c.knee,
                ankle: c.ankle,
                toe: c.toe,
                heel,
                toe_tip,
                foot_length,
                calibration_frames,
            }
        })
        .collect();
    Rig { legs }
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    leg: Vec<RigFileLeg>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFileLeg {
    name: String,
    side: Option<Side>,
    kind: Option<LegKind>,
    chain: Vec<String>,
    heel: Option<RigFilePoint>,
    toe: Option<RigFilePoint>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFilePoint {
    joint: String,
    offset: [f32; 3],
}

/// Where a rig file for `clip_path` would be found, if one exists: `<stem>.rig.toml`,
/// `<stem>.rig.json`, then `rig.toml` in the same folder.
pub fn find_rig_file(clip_path: &Path) -> Option<PathBuf> {
    let dir = clip_path.parent().unwrap_or(Path::new("."));
    let stem = clip_path.file_stem()?.to_string_lossy().into_owned();
    [
        dir.join(format!("{stem}.rig.toml")),
        dir.join(format!("{stem}.rig.json")),
        dir.join("rig.toml"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Reads a rig file (TOML, or JSON for a `.json` extension) and resolves it against `skel`.
pub fn read_rig_file(path: &Path, skel: &Skeleton) -> Result<Vec<LegChain>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    parse_rig_file(&text, is_json, skel, &path.display().to_string())
}

/// Parses rig-file text (see the module docs) against `skel`.
pub fn parse_rig_file(
    text: &str,
    is_json: bool,
    skel: &Skeleton,
    source: &str,
) -> Result<Vec<LegChain>> {
    let file: RigFile = if is_json {
        serde_json::from_str(text).map_err(|e| Error::Rig(format!("{source}: {e}")))?
    } else {
        toml::from_str(text).map_err(|e| Error::Rig(format!("{source}: {e}")))?
    };
    if file.leg.is_empty() {
        return Err(Error::Rig(format!(
            "{source}: the rig file lists no [[leg]]"
        )));
    }
    let joint = |name: &str, leg: &str| -> Result<usize> {
        skel.find(name).ok_or_else(|| {
            Error::Rig(format!(
                "{source}: leg `{leg}` names joint `{name}`, which the skeleton does not have"
            ))
        })
    };
    let mut chains = Vec::new();
    for l in &file.leg {
        if !(3..=4).contains(&l.chain.len()) {
            return Err(Error::Rig(format!(
                "{source}: leg `{}`: chain must list 3 or 4 joints (hip, knee, ankle[, toe]), found {}",
                l.name,
                l.chain.len()
            )));
        }
        let ids: Vec<usize> = l
            .chain
            .iter()
            .map(|n| joint(n, &l.name))
            .collect::<Result<_>>()?;
        for w in ids.windows(2) {
            if !skel.is_ancestor(w[0], w[1]) || w[0] == w[1] {
                return Err(Error::Rig(format!(
                    "{source}: leg `{}`: `{}` is not an ancestor of `{}`",
                    l.name, skel.joints[w[0]].name, skel.joints[w[1]].name
                )));
            }
        }
        let side = match l.side {
            Some(s) => s,
            None => side_and_role(&l.name)
                .0
                .or(side_and_role(&l.chain[2]).0)
                .ok_or_else(|| {
                    Error::Rig(format!(
                        "{source}: leg `{}`: cannot tell its side from the names; add side = \"left\" or \"right\"",
                        l.name
                    ))
                })?,
        };
        let point = |p: &Option<RigFilePoint>| -> Result<Option<SolePoint>> {
            p.as_ref()
                .map(|p| {
                    Ok(SolePoint {
                        joint: joint(&p.joint, &l.name)?,
                        offset: Vec3::from(p.offset),
                    })
                })
                .transpose()
        };
        chains.push(LegChain {
            name: l.name.clone(),
            side,
            kind: l.kind.unwrap_or(LegKind::Leg),
            hip: ids[0],
            knee: ids[1],
            ankle: ids[2],
            toe: ids.get(3).copied(),
            heel: point(&l.heel)?,
            toe_tip: point(&l.toe)?,
        });
    }
    Ok(chains)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_names_of_every_convention() {
        assert_eq!(name_words("LeftUpLeg"), ["left", "up", "leg"]);
        assert_eq!(name_words("UpperLeg_L"), ["upper", "leg", "l"]);
        assert_eq!(name_words("lHip"), ["l", "hip"]);
        assert_eq!(name_words("LHipJoint"), ["l", "hip", "joint"]);
        assert_eq!(name_words("mixamorig:LeftToeBase"), ["left", "toe", "base"]);
        assert_eq!(name_words("Spine1"), ["spine", "1"]);
        assert_eq!(name_words("joint_Root"), ["joint", "root"]);
    }

    #[test]
    fn roles_and_sides() {
        assert_eq!(side_and_role("Foot_L"), (Some(Side::Left), Role::Ankle));
        assert_eq!(side_and_role("rAnkle"), (Some(Side::Right), Role::Ankle));
        assert_eq!(side_and_role("LeftToeBase"), (Some(Side::Left), Role::Toe));
        assert_eq!(side_and_role("lToeJoint"), (Some(Side::Left), Role::Toe));
        assert_eq!(side_and_role("RightHand"), (Some(Side::Right), Role::Hand));
        assert_eq!(side_and_role("LeftHandIndex1").1, Role::Other);
        assert_eq!(side_and_role("LeftFootIndex1").1, Role::Other);
    }
}
