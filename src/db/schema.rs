//! The database schema: what each feature dimension means and how it was normalised, the
//! sample distances and times, tags, skeletons and rigs. Stored as JSON in the `Schema`
//! section (small: parsed once at open).

use serde::{Deserialize, Serialize};

/// The tags the bake sets on frames by what they show (not from names), each forbidden for
/// ground locomotion by default (`Settings::forbid_tags`).
pub const FRAME_TAGS: [&str; 2] = [OFF_FLOOR, LOW_BODY];

/// The frame tag of frames where the body is not carried upright on its legs: the legs'
/// hip joints, on average, lower than the bake's `LOW_BODY_HIPS` leg lengths above the
/// floor (crawling, crouching low, kneeling, sitting, lying).
pub const LOW_BODY: &str = "low_body";

/// The frame tag of frames whose support is not the clip's floor: a foot planted well above
/// it (standing or stepping on an obstacle, climbing), all feet off the ground for longer
/// than a stride's flight (a jump; in a looping clip, flights shorter than half its cycle
/// are its gait's), or a foot lifted over something (stepping over an obstacle: the bake's
/// `HIGH_STEP_*`). Ground locomotion forbids it by default (`Settings::forbid_tags`).
pub const OFF_FLOOR: &str = "off_floor";

/// A group of feature dimensions normalised together and weighted as one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureGroup {
    /// Group name (`trajectory_position`, `foot_velocity`, ...).
    pub name: String,
    /// First dimension.
    pub start: usize,
    /// One past the last dimension.
    pub end: usize,
    /// Weight folded into the stored features (a group baked with weight 0 is stored with
    /// weight 1 and disabled by `default_multiplier` instead).
    pub folded_weight: f32,
    /// The group's standard deviation (one for all its dimensions), in raw units.
    pub scale: f32,
    /// Default query-time multiplier of the squared differences: 1 for enabled groups, 0 for
    /// groups baked with weight 0 (such as the time samples, kept for comparison).
    pub default_multiplier: f32,
}

/// A joint of a stored skeleton.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointInfo {
    /// Name.
    pub name: String,
    /// Parent index.
    pub parent: Option<usize>,
    /// Rest offset, metres.
    pub offset: [f32; 3],
    /// Whether its translation is animated (stored per frame in `Poses`).
    pub translated: bool,
}

/// A sole point of a stored rig.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointInfo {
    /// Joint.
    pub joint: usize,
    /// Offset in the joint's space, metres.
    pub offset: [f32; 3],
}

/// A leg of a stored rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LegInfo {
    /// Leg name.
    pub name: String,
    /// Hip, knee, ankle joints.
    pub chain: [usize; 3],
    /// Toe joint.
    pub toe: Option<usize>,
    /// Heel sole point.
    pub heel: PointInfo,
    /// Toe sole point.
    pub toe_tip: PointInfo,
    /// Foot length, metres.
    pub foot_length: f32,
}

/// A skeleton and its rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkeletonInfo {
    /// Joints, parents first.
    pub joints: Vec<JointInfo>,
    /// Legs, in the database's leg order.
    pub legs: Vec<LegInfo>,
}

impl SkeletonInfo {
    /// Whether `other` has the same joints (names and parents, in order): poses of the two
    /// match joint by joint (a clip and its mirror image, one performer's takes), whatever
    /// their rest offsets.
    pub fn same_joints(&self, other: &SkeletonInfo) -> bool {
        self.joints.len() == other.joints.len()
            && self
                .joints
                .iter()
                .zip(&other.joints)
                .all(|(a, b)| a.name == b.name && a.parent == b.parent)
    }

    /// Joints whose translation is stored per frame.
    pub fn translated_joints(&self) -> impl Iterator<Item = usize> + '_ {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.translated)
            .map(|(i, _)| i)
    }

    /// Bytes of poses per frame: `i16×4` per joint, `f32×3` per translated joint.
    pub fn pose_bytes_per_frame(&self) -> usize {
        8 * self.joints.len() + 12 * self.translated_joints().count()
    }
}

/// How the poses were stored and what that costs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInfo {
    /// `"i16x4"`: unit quaternions quantised to 16 bits per component.
    pub rotation_encoding: String,
    /// Largest joint position error over every baked frame from quantisation and from
    /// un-animated translations taken as rest offsets, metres.
    pub max_position_error: f32,
}

/// The schema of a database.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schema {
    /// Name of every feature dimension.
    pub columns: Vec<String>,
    /// Feature groups.
    pub groups: Vec<FeatureGroup>,
    /// Mean of every dimension (subtracted before scaling).
    pub mean: Vec<f32>,
    /// Distances (metres along the root path) of the future trajectory samples.
    pub distances: Vec<f32>,
    /// Times (seconds) of the time-based trajectory samples.
    pub times: Vec<f32>,
    /// Leg names, in leg order.
    pub legs: Vec<String>,
    /// Tag names: bit `i` of a tag mask is `tags[i]`.
    pub tags: Vec<String>,
    /// Clip names, indexed by `ClipRecord::name`.
    pub clip_names: Vec<String>,
    /// Skeletons, indexed by `ClipRecord::skeleton`.
    pub skeletons: Vec<SkeletonInfo>,
    /// Pose storage.
    pub poses: PoseInfo,
    /// Seconds before a one-shot clip's end that are flagged `END_ZONE`.
    pub end_zone: f32,
    /// Root speed below which a clip counts as stopped, m/s.
    pub stop_speed: f32,
}

impl Schema {
    /// The group called `name`.
    pub fn group(&self, name: &str) -> Option<&FeatureGroup> {
        self.groups.iter().find(|g| g.name == name)
    }

    /// Default per-dimension multipliers of the squared differences.
    pub fn default_multipliers(&self) -> Vec<f32> {
        let mut m = vec![1.0; self.columns.len()];
        for g in &self.groups {
            for v in &mut m[g.start..g.end] {
                *v = g.default_multiplier;
            }
        }
        m
    }

    /// Per dimension, the group weight folded into the stored features (their typical
    /// spread: features are normalised per group, then weighted).
    pub fn dim_spread(&self) -> Vec<f32> {
        let mut s = vec![1.0f32; self.columns.len()];
        for g in &self.groups {
            for v in &mut s[g.start..g.end] {
                *v = g.folded_weight;
            }
        }
        s
    }

    /// Multipliers for new group weights: `(new / folded)²` per dimension (groups not named
    /// keep their defaults).
    pub fn multipliers_for(&self, weights: &[(&str, f32)]) -> Vec<f32> {
        let mut m = self.default_multipliers();
        for (name, w) in weights {
            if let Some(g) = self.group(name) {
                let r = w / g.folded_weight;
                for v in &mut m[g.start..g.end] {
                    *v = r * r;
                }
            }
        }
        m
    }
}
