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
    let mut chains = Vec::new();
    for &(f, side) in &feet {
        let Some((hip, knee, ankle, side)) = chain_of(f, side) else {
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
         ankle, toe]; see the README section \"Rig files\"",
        names.join(", ")
    ))
}

/// Completes leg chains with sole points measured on the clip (in metres, ground at y = 0),
/// unless the chain gives them.
pub fn build_rig(clip: &Clip, model: &PoseColumns, chains: &[LegChain]) -> Rig {
    let skel = &clip.skeleton;
    let legs = chains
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
            // The reference frame: the foot lowest and flattest while planted (slow ankle),
            // so calibration poses (a T-pose first frame) are never chosen.
            let frames = model.frames();
            let ankle_speed = |f: usize| {
                let (a, b) = (f.saturating_sub(1), (f + 1).min(frames.saturating_sub(1)));
                let d = model.translation(c.ankle, b) - model.translation(c.ankle, a);
                d.length() / (b - a).max(1) as f32 / clip.frame_time as f32
            };
            let leg_scale =
                skel.joints[c.knee].offset.length() + skel.joints[c.ankle].offset.length();
            let planted: Vec<usize> = (0..frames)
                .filter(|&f| ankle_speed(f) < 0.25 * leg_scale)
                .collect();
            let candidates = if planted.is_empty() {
                (0..frames).collect()
            } else {
                planted
            };
            let reference = candidates
                .into_iter()
                .min_by(|&a, &b| {
                    let s = |f| {
                        model.translation(c.ankle, f).y
                            + model.transform_point(front_joint, f, front_local).y
                    };
                    s(a).total_cmp(&s(b))
                })
                .unwrap_or(0);
            let to_local = |joint: usize, world: Vec3| -> Vec3 {
                if model.frames() == 0 {
                    return Vec3::ZERO;
                }
                model.rotation(joint, reference).inverse()
                    * (world - model.translation(joint, reference))
            };
            let ground = |p: Vec3| Vec3::new(p.x, 0.0, p.z);
            let front_world = if model.frames() > 0 {
                ground(model.transform_point(front_joint, reference, front_local))
            } else {
                Vec3::ZERO
            };
            let toe_tip = c.toe_tip.unwrap_or(SolePoint {
                joint: front_joint,
                offset: to_local(front_joint, front_world),
            });
            let heel = c.heel.unwrap_or_else(|| match c.toe {
                Some(_) if model.frames() > 0 => SolePoint {
                    joint: c.ankle,
                    offset: to_local(c.ankle, ground(model.translation(c.ankle, reference))),
                },
                _ => toe_tip,
            });
            let foot_length = if model.frames() > 0 {
                let h = heel.position(model, reference);
                let t = toe_tip.position(model, reference);
                Vec3::new(t.x - h.x, 0.0, t.z - h.z).length()
            } else {
                0.0
            };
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
