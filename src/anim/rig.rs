//! Leg rigs: for each leg the joint chain and the foot's sole points.
//!
//! A rig says which joints are legs (any number of them: two for a biped, four for a dog)
//! and where each foot touches the ground. Sole points are fixed to a bone, so they follow
//! the animation: the **heel** point rides on the ankle bone, the **toe** point on the toe
//! bone (the ball of the foot). Digitigrade feet (a dog's paws) have one contact point and
//! use it for both, with a foot length of zero.

use glam::Vec3;

use super::poses::PoseColumns;

/// Which side of the body a leg is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The character's left (+X when facing +Z).
    Left,
    /// The character's right.
    Right,
}

/// Whether a leg is a front or hind leg (quadrupeds) or simply a leg (bipeds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LegKind {
    /// A biped's leg.
    Leg,
    /// A quadruped's front leg (`Shoulder → Arm → ForeArm → Hand`).
    Front,
    /// A quadruped's hind leg (`UpLeg → Leg → Foot`).
    Hind,
}

/// A point fixed to a bone: `offset` in the joint's local space, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolePoint {
    /// The joint the point rides on.
    pub joint: usize,
    /// Offset in that joint's space.
    pub offset: Vec3,
}

impl SolePoint {
    /// Model-space position of the point at `frame`.
    pub fn position(&self, model: &PoseColumns, frame: usize) -> Vec3 {
        model.transform_point(self.joint, frame, self.offset)
    }
}

/// One leg: a two-bone chain (hip → knee → ankle), an optional toe joint, and sole points.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    /// `left`, `right`, `front_left`, ... (or the rig file's name).
    pub name: String,
    /// Side of the body.
    pub side: Side,
    /// Front, hind or plain leg.
    pub kind: LegKind,
    /// Upper joint of the chain (hip, or shoulder joint of a front leg).
    pub hip: usize,
    /// Middle joint (knee, or elbow of a front leg).
    pub knee: usize,
    /// End joint of the two-bone chain (ankle, or wrist of a front leg).
    pub ankle: usize,
    /// Toe joint, when the foot has one.
    pub toe: Option<usize>,
    /// Back sole point (under the ankle).
    pub heel: SolePoint,
    /// Front sole point (under the ball or toe tip; the paw for digitigrade feet).
    pub toe_tip: SolePoint,
    /// Horizontal heel-to-toe distance with the foot flat, metres (0 for one contact
    /// point).
    pub foot_length: f32,
    /// How many frames with the foot standing flat calibrated the sole points (0: none
    /// were found, the points are dropped to y = 0 at the foot's lowest frame, or they
    /// came from a rig file).
    pub calibration_frames: usize,
}

impl Leg {
    /// The chain's joints: hip, knee, ankle and toe if any.
    pub fn chain(&self) -> Vec<usize> {
        let mut c = vec![self.hip, self.knee, self.ankle];
        c.extend(self.toe);
        c
    }
}

/// The legs of a skeleton, front legs first, then left before right.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rig {
    /// The legs.
    pub legs: Vec<Leg>,
}

impl Rig {
    /// Whether the rig has front legs (a quadruped).
    pub fn is_quadruped(&self) -> bool {
        self.legs.iter().any(|l| l.kind == LegKind::Front)
    }
}
