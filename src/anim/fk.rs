//! Forward kinematics: local joint transforms to model space.
//!
//! [`forward_kinematics`] is the batched form: it walks the joints once, parents first, and
//! for each joint transforms all frames of the clip in 8-wide SIMD lanes over the pose
//! columns. [`forward_kinematics_per_frame`] is the textbook per-frame loop, kept as the
//! reference the batched form is tested and benchmarked against. [`pose_to_model`] is the
//! form for one pose in plain arrays (the runtime's), over any subset of joints.

use glam::{Quat, Vec3};
use wide::f32x8;

use super::poses::{COMPONENTS, LANES, PoseColumns};
use super::skeleton::Skeleton;

/// Model-space transforms of every joint for every frame of `local`, written into `model`
/// (resized as needed; its allocation is reused).
pub fn forward_kinematics(skeleton: &Skeleton, local: &PoseColumns, model: &mut PoseColumns) {
    assert_eq!(
        skeleton.joint_count(),
        local.joints(),
        "pose columns do not match the skeleton"
    );
    model.reset(local.joints(), local.frames());
    let s = local.stride();
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let (before, out) = model.split_at_joint_mut(j);
        let loc = local.joint_block(j);
        match joint.parent {
            None => out.copy_from_slice(loc),
            Some(p) => {
                let par = &before[p * COMPONENTS * s..][..COMPONENTS * s];
                compose_columns(par, loc, out, s);
            }
        }
    }
}

/// `out = parent ∘ local` for every frame of one joint (7 columns of `stride` values each).
fn compose_columns(parent: &[f32], local: &[f32], out: &mut [f32], stride: usize) {
    let col = |b: &[f32], c: usize, k: usize| -> f32x8 {
        let chunk: [f32; LANES] = b[c * stride + k * LANES..][..LANES]
            .try_into()
            .expect("columns are padded to LANES");
        f32x8::from(chunk)
    };
    for k in 0..stride / LANES {
        let (ax, ay, az, aw) = (
            col(parent, 0, k),
            col(parent, 1, k),
            col(parent, 2, k),
            col(parent, 3, k),
        );
        let (bx, by, bz, bw) = (
            col(local, 0, k),
            col(local, 1, k),
            col(local, 2, k),
            col(local, 3, k),
        );
        // Quaternion product a * b.
        let qw = aw * bw - ax * bx - ay * by - az * bz;
        let qx = aw * bx + ax * bw + ay * bz - az * by;
        let qy = aw * by - ax * bz + ay * bw + az * bx;
        let qz = aw * bz + ax * by - ay * bx + az * bw;
        // Rotate the local translation by a: v + w t + q × t with t = 2 q × v.
        let (vx, vy, vz) = (col(local, 4, k), col(local, 5, k), col(local, 6, k));
        let two = f32x8::splat(2.0);
        let tx = two * (ay * vz - az * vy);
        let ty = two * (az * vx - ax * vz);
        let tz = two * (ax * vy - ay * vx);
        let rx = vx + aw * tx + (ay * tz - az * ty);
        let ry = vy + aw * ty + (az * tx - ax * tz);
        let rz = vz + aw * tz + (ax * ty - ay * tx);
        let px = col(parent, 4, k) + rx;
        let py = col(parent, 5, k) + ry;
        let pz = col(parent, 6, k) + rz;
        for (c, v) in [qx, qy, qz, qw, px, py, pz].into_iter().enumerate() {
            out[c * stride + k * LANES..][..LANES].copy_from_slice(&v.to_array());
        }
    }
}

/// Model-space transform of one joint in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Rotation.
    pub rotation: Quat,
    /// Translation.
    pub translation: Vec3,
}

/// Model-space rotations and positions of one pose, for the joints of `order` (parents
/// before children; a joint's parent must be in `order` or already computed): `rot` and
/// `pos` are the local transforms, `parents` the hierarchy.
#[inline]
pub fn pose_to_model(
    parents: &[Option<usize>],
    order: &[usize],
    rot: &[Quat],
    pos: &[Vec3],
    model_rot: &mut [Quat],
    model_pos: &mut [Vec3],
) {
    for &j in order {
        match parents[j] {
            Some(p) => {
                model_rot[j] = model_rot[p] * rot[j];
                model_pos[j] = model_pos[p] + model_rot[p] * pos[j];
            }
            None => {
                model_rot[j] = rot[j];
                model_pos[j] = pos[j];
            }
        }
    }
}

/// The per-frame reference: for each frame, each joint in order, with glam types. Writes
/// `frames × joints` transforms, frame-major, into `out`.
pub fn forward_kinematics_per_frame(
    skeleton: &Skeleton,
    local: &PoseColumns,
    out: &mut Vec<Transform>,
) {
    let joints = skeleton.joint_count();
    out.clear();
    out.reserve(joints * local.frames());
    for f in 0..local.frames() {
        let base = out.len();
        for (j, joint) in skeleton.joints.iter().enumerate() {
            let lq = local.rotation(j, f);
            let lt = local.translation(j, f);
            let t = match joint.parent {
                None => Transform {
                    rotation: lq,
                    translation: lt,
                },
                Some(p) => {
                    let pt = out[base + p];
                    Transform {
                        rotation: pt.rotation * lq,
                        translation: pt.translation + pt.rotation * lt,
                    }
                }
            };
            out.push(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::skeleton::Joint;

    fn chain(n: usize) -> Skeleton {
        Skeleton {
            joints: (0..n)
                .map(|i| Joint {
                    name: format!("j{i}"),
                    parent: i.checked_sub(1).map(|p| p / 2),
                    offset: Vec3::new(0.1, 0.2, 0.0),
                    channels: vec![],
                })
                .collect(),
            end_sites: vec![],
        }
    }

    #[test]
    fn batched_matches_per_frame() {
        let skel = chain(9);
        let frames = 13;
        let mut local = PoseColumns::identity(9, frames);
        for j in 0..9 {
            for f in 0..frames {
                let q = Quat::from_euler(
                    glam::EulerRot::ZXY,
                    0.1 * j as f32 + 0.05 * f as f32,
                    -0.3 + 0.02 * f as f32,
                    0.7 * j as f32,
                );
                local.set(j, f, q, Vec3::new(j as f32 * 0.1, f as f32 * 0.01, 0.3));
            }
        }
        let mut model = PoseColumns::default();
        forward_kinematics(&skel, &local, &mut model);
        let mut reference = Vec::new();
        forward_kinematics_per_frame(&skel, &local, &mut reference);
        for f in 0..frames {
            for j in 0..9 {
                let r = reference[f * 9 + j];
                assert!(model.rotation(j, f).dot(r.rotation).abs() > 1.0 - 1e-5);
                assert!((model.translation(j, f) - r.translation).length() < 1e-5);
            }
        }
    }
}
