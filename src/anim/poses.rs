//! Per-frame joint transforms of a whole clip, stored as columns (structure of arrays).
//!
//! ```text
//!  data: [ joint 0 ][ joint 1 ] ... [ joint J-1 ]
//!  joint block:  qx[stride] qy[stride] qz[stride] qw[stride] tx[stride] ty[stride] tz[stride]
//!  stride = frames rounded up to a multiple of 8 (LANES); the padding frames hold identity
//! ```
//!
//! Every per-frame quantity of one joint is contiguous, so an operation over all frames of a
//! joint (forward kinematics, unit conversion, character-space conversion) streams through
//! memory in 8-wide SIMD lanes with no remainder loop.

use glam::{Quat, Vec3};

/// SIMD width the columns are padded to.
pub const LANES: usize = 8;
/// Components stored per joint and frame: rotation xyzw, translation xyz.
pub const COMPONENTS: usize = 7;

/// Component indices within a joint block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Component {
    /// Rotation x.
    Qx = 0,
    /// Rotation y.
    Qy,
    /// Rotation z.
    Qz,
    /// Rotation w.
    Qw,
    /// Translation x.
    Tx,
    /// Translation y.
    Ty,
    /// Translation z.
    Tz,
}

/// Rotations and translations of `joints` joints over `frames` frames, in columns.
///
/// The same type holds local (parent-relative) poses and model-space poses; which one it is
/// follows from where it came from (`Clip::local` or [`crate::anim::fk::forward_kinematics`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseColumns {
    joints: usize,
    frames: usize,
    stride: usize,
    data: Vec<f32>,
}

impl PoseColumns {
    /// Identity transforms for every joint and frame.
    pub fn identity(joints: usize, frames: usize) -> Self {
        let mut p = PoseColumns::default();
        p.reset(joints, frames);
        p
    }

    /// Resizes to `joints × frames` and sets every transform to identity. Reuses the
    /// allocation when it is large enough.
    pub fn reset(&mut self, joints: usize, frames: usize) {
        self.joints = joints;
        self.frames = frames;
        self.stride = frames.div_ceil(LANES) * LANES;
        self.data.clear();
        self.data.resize(joints * COMPONENTS * self.stride, 0.0);
        for j in 0..joints {
            let s = self.stride;
            self.joint_block_mut(j)[Component::Qw as usize * s..][..s].fill(1.0);
        }
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Frames rounded up to a multiple of [`LANES`]: the length of every column.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// One component of one joint over all frames, padding included (`stride` values).
    pub fn column(&self, joint: usize, c: Component) -> &[f32] {
        &self.joint_block(joint)[c as usize * self.stride..][..self.stride]
    }

    /// Mutable access to one column.
    pub fn column_mut(&mut self, joint: usize, c: Component) -> &mut [f32] {
        let s = self.stride;
        &mut self.joint_block_mut(joint)[c as usize * s..][..s]
    }

    /// All seven columns of a joint, back to back.
    pub fn joint_block(&self, joint: usize) -> &[f32] {
        let n = COMPONENTS * self.stride;
        &self.data[joint * n..][..n]
    }

    /// Mutable joint block.
    pub fn joint_block_mut(&mut self, joint: usize) -> &mut [f32] {
        let n = COMPONENTS * self.stride;
        &mut self.data[joint * n..][..n]
    }

    /// Joint blocks `[0, joint)` and the block of `joint`, for in-place parent→child passes.
    pub(crate) fn split_at_joint_mut(&mut self, joint: usize) -> (&[f32], &mut [f32]) {
        let n = COMPONENTS * self.stride;
        let (before, rest) = self.data.split_at_mut(joint * n);
        (before, &mut rest[..n])
    }

    /// Rotation of `joint` at `frame`.
    #[inline]
    pub fn rotation(&self, joint: usize, frame: usize) -> Quat {
        let b = self.joint_block(joint);
        let s = self.stride;
        Quat::from_xyzw(b[frame], b[s + frame], b[2 * s + frame], b[3 * s + frame])
    }

    /// Translation of `joint` at `frame`.
    #[inline]
    pub fn translation(&self, joint: usize, frame: usize) -> Vec3 {
        let b = self.joint_block(joint);
        let s = self.stride;
        Vec3::new(b[4 * s + frame], b[5 * s + frame], b[6 * s + frame])
    }

    /// A point given in the space of `joint`, transformed by the joint's transform at `frame`.
    #[inline]
    pub fn transform_point(&self, joint: usize, frame: usize, p: Vec3) -> Vec3 {
        self.translation(joint, frame) + self.rotation(joint, frame) * p
    }

    /// Sets the transform of `joint` at `frame`.
    #[inline]
    pub fn set(&mut self, joint: usize, frame: usize, rotation: Quat, translation: Vec3) {
        let s = self.stride;
        let b = self.joint_block_mut(joint);
        let v = [
            rotation.x,
            rotation.y,
            rotation.z,
            rotation.w,
            translation.x,
            translation.y,
            translation.z,
        ];
        for (c, x) in v.into_iter().enumerate() {
            b[c * s + frame] = x;
        }
    }

    /// Sets the translation of `joint` at `frame`, keeping its rotation.
    #[inline]
    pub fn set_translation(&mut self, joint: usize, frame: usize, t: Vec3) {
        let s = self.stride;
        let b = self.joint_block_mut(joint);
        b[4 * s + frame] = t.x;
        b[5 * s + frame] = t.y;
        b[6 * s + frame] = t.z;
    }

    /// Multiplies every translation by `s` (unit conversion).
    pub fn scale_translations(&mut self, s: f32) {
        for j in 0..self.joints {
            for c in [Component::Tx, Component::Ty, Component::Tz] {
                for v in self.column_mut(j, c) {
                    *v *= s;
                }
            }
        }
    }

    /// Frames `[start, end)` as a new set of columns.
    pub fn slice_frames(&self, start: usize, end: usize) -> PoseColumns {
        assert!(
            start <= end && end <= self.frames,
            "frame range out of bounds"
        );
        let mut out = PoseColumns::identity(self.joints, end - start);
        for j in 0..self.joints {
            for c in 0..COMPONENTS {
                let comp = component_from_index(c);
                let src = &self.column(j, comp)[start..end];
                out.column_mut(j, comp)[..end - start].copy_from_slice(src);
            }
        }
        out
    }
}

fn component_from_index(c: usize) -> Component {
    use Component::*;
    [Qx, Qy, Qz, Qw, Tx, Ty, Tz][c]
}
