//! Root motion: the simulation bone, the character's ground-projected position and heading
//! per frame.
//!
//! Character space is the frame of the simulation bone: origin on the ground under the
//! character, +Z its heading, Y up. Features, stride offsets and stance positions are
//! stored in it.

use glam::{Quat, Vec3};

use super::poses::PoseColumns;
use super::rotation::yaw_quat;

/// Per-frame root trajectory of a clip (columns, one value per frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RootMotion {
    /// Seconds per frame.
    pub frame_time: f64,
    /// Ground-projected position (y = 0), metres.
    pub position: Vec<Vec3>,
    /// Heading in radians, unwrapped (continuous, may leave (-π, π]).
    pub yaw: Vec<f32>,
    /// Horizontal distance travelled since frame 0, metres.
    pub distance: Vec<f32>,
}

impl RootMotion {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.position.len()
    }

    /// Rotation of the simulation bone at `frame`.
    pub fn rotation(&self, frame: usize) -> Quat {
        yaw_quat(self.yaw[frame])
    }

    /// A world (model-space) point expressed in character space at `frame`.
    pub fn to_character(&self, frame: usize, p: Vec3) -> Vec3 {
        self.rotation(frame).inverse() * (p - self.position[frame])
    }

    /// A character-space point at `frame` expressed in world space.
    pub fn to_world(&self, frame: usize, p: Vec3) -> Vec3 {
        self.position[frame] + self.rotation(frame) * p
    }

    /// Root motion from `frame - 1` to `frame`: translation in the character space of
    /// `frame - 1`, and yaw change. Zero at frame 0.
    pub fn delta(&self, frame: usize) -> (Vec3, f32) {
        if frame == 0 || frame >= self.frames() {
            return (Vec3::ZERO, 0.0);
        }
        let d = self.position[frame] - self.position[frame - 1];
        (
            self.rotation(frame - 1).inverse() * d,
            self.yaw[frame] - self.yaw[frame - 1],
        )
    }

    /// Total horizontal distance travelled, metres.
    pub fn path_length(&self) -> f32 {
        self.distance.last().copied().unwrap_or(0.0)
    }

    /// Speed at each frame (central differences of distance), metres per second.
    pub fn speeds(&self) -> Vec<f32> {
        let n = self.frames();
        let dt = self.frame_time as f32;
        (0..n)
            .map(|f| {
                if n < 2 {
                    return 0.0;
                }
                let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
                (self.distance[b] - self.distance[a]) / ((b - a) as f32 * dt)
            })
            .collect()
    }

    /// Model-space poses expressed in character space, frame by frame.
    pub fn character_space(&self, model: &PoseColumns) -> PoseColumns {
        let mut out = model.clone();
        for f in 0..model.frames().min(self.frames()) {
            let inv = self.rotation(f).inverse();
            for j in 0..model.joints() {
                out.set(
                    j,
                    f,
                    inv * model.rotation(j, f),
                    inv * (model.translation(j, f) - self.position[f]),
                );
            }
        }
        out
    }
}
