//! An animation clip: a skeleton, a frame rate and local joint transforms per frame.

use super::fk::forward_kinematics;
use super::poses::PoseColumns;
use super::skeleton::Skeleton;

/// An imported clip, in metres, seconds and radians.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    /// Name (file stem for imported clips).
    pub name: String,
    /// The skeleton the poses animate.
    pub skeleton: Skeleton,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Local (parent-relative) joint transforms per frame.
    pub local: PoseColumns,
}

impl Clip {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.local.frames()
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Duration in seconds (frames × frame time).
    pub fn duration(&self) -> f64 {
        self.frames() as f64 * self.frame_time
    }

    /// Model-space transforms of every joint and frame (batched forward kinematics).
    pub fn model_poses(&self) -> PoseColumns {
        let mut model = PoseColumns::default();
        forward_kinematics(&self.skeleton, &self.local, &mut model);
        model
    }

    /// Converts lengths by `s` (offsets and translations), e.g. 0.01 for centimetres.
    pub fn scale(&mut self, s: f32) {
        self.skeleton.scale(s);
        self.local.scale_translations(s);
    }
}
