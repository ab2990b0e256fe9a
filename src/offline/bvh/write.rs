//! The BVH writer: the inverse of the parser for every clip it can represent.

use std::fmt::Write as _;
use std::path::Path;

use glam::{DQuat, Quat, Vec3};

use crate::anim::Clip;
use crate::anim::rotation::RotationOrder;
use crate::anim::skeleton::Channel;
use crate::error::{Error, Result};

/// Writes `clip` as BVH text. Lengths are divided by `scale_to_metres` (1.0 writes metres,
/// 0.01 centimetres). Numbers are written in the shortest form that reads back to the same
/// `f32`, so parsing the text with the same scale gives the clip back (rotations through
/// Euler angles, equal to within float rounding).
///
/// Joints must be in depth-first order (as every parsed skeleton is) and have either no
/// rotation channels or three about distinct axes. Clips BVH cannot hold are refused with
/// [`Error::Unsupported`] rather than written as text that would not read back: joint
/// names that the parser would read differently (empty, with a line break, leading or
/// trailing whitespace or a trailing `{`), values that are not finite after unit
/// conversion, and a frame time that is not positive.
pub fn to_bvh_string(clip: &Clip, scale_to_metres: f32) -> Result<String> {
    if !(scale_to_metres.is_finite() && scale_to_metres > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "scale_to_metres must be positive, got {scale_to_metres}"
        )));
    }
    if !(clip.frame_time.is_finite() && clip.frame_time > 0.0) {
        return Err(Error::Unsupported(format!(
            "frame time {}: BVH needs a positive frame time",
            clip.frame_time
        )));
    }
    let skel = &clip.skeleton;
    skel.validate().map_err(Error::Unsupported)?;
    check_depth_first(clip)?;
    for j in &skel.joints {
        check_name(&j.name)?;
    }
    let orders: Vec<_> = skel
        .joints
        .iter()
        .map(|j| {
            let n_rot = j
                .channels
                .iter()
                .filter(|c| matches!(c, Channel::Rotation(_)))
                .count();
            match (n_rot, j.rotation_order()) {
                (0, _) => Ok(None),
                (3, Some(order)) => Ok(Some(order)),
                _ => Err(Error::Unsupported(format!(
                    "joint `{}`: the BVH writer needs 0 or 3 rotation channels about distinct axes",
                    j.name
                ))),
            }
        })
        .collect::<Result<_>>()?;

    let inv = 1.0 / scale_to_metres;
    let mut out =
        String::with_capacity(64 * skel.joint_count() + 16 * clip.frames() * skel.channel_count());
    out.push_str("HIERARCHY\n");
    // Depth-first emission: open joint j, its channels, its end sites, then its children.
    let mut open: Vec<usize> = Vec::new();
    for (j, joint) in skel.joints.iter().enumerate() {
        while let Some(&top) = open.last() {
            if Some(top) == joint.parent {
                break;
            }
            open.pop();
            close_block(&mut out, open.len());
        }
        let depth = open.len();
        let indent = "\t".repeat(depth);
        let kw = if joint.parent.is_none() {
            "ROOT"
        } else {
            "JOINT"
        };
        let o = finite(joint.offset * inv, &joint.name, "OFFSET")?;
        let _ = writeln!(out, "{indent}{kw} {}\n{indent}{{", joint.name);
        let _ = writeln!(out, "{indent}\tOFFSET {} {} {}", o.x, o.y, o.z);
        if !joint.channels.is_empty() {
            let names: Vec<_> = joint.channels.iter().map(|c| c.bvh_name()).collect();
            let _ = writeln!(
                out,
                "{indent}\tCHANNELS {} {}",
                names.len(),
                names.join(" ")
            );
        }
        for e in skel.end_sites_of(j) {
            let o = finite(e.offset * inv, &joint.name, "End Site OFFSET")?;
            let _ = writeln!(
                out,
                "{indent}\tEnd Site\n{indent}\t{{\n{indent}\t\tOFFSET {} {} {}\n{indent}\t}}",
                o.x, o.y, o.z
            );
        }
        open.push(j);
    }
    while open.pop().is_some() {
        close_block(&mut out, open.len());
    }

    let _ = write!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}\n",
        clip.frames(),
        clip.frame_time
    );
    for f in 0..clip.frames() {
        let mut first = true;
        for (j, joint) in skel.joints.iter().enumerate() {
            let t = clip.local.translation(j, f) * inv;
            let angles = orders[j].map(|o| euler_degrees(o, clip.local.rotation(j, f)));
            let mut rot_index = 0;
            for c in &joint.channels {
                let v = match *c {
                    Channel::Position(a) => t[a.index()],
                    Channel::Rotation(_) => {
                        let deg = angles.expect("order checked above")[rot_index];
                        rot_index += 1;
                        deg
                    }
                };
                if !v.is_finite() {
                    return Err(Error::Unsupported(format!(
                        "joint `{}`, frame {f}: {} value {v} is not a finite number",
                        joint.name,
                        c.bvh_name()
                    )));
                }
                if !first {
                    out.push(' ');
                }
                first = false;
                let _ = write!(out, "{v}");
            }
        }
        out.push('\n');
    }
    Ok(out)
}

/// `q` as angles in degrees about the axes of `order` (composed left to right).
///
/// Near gimbal lock (the middle angle near ±90°) the first and last angles are
/// ill-conditioned: computed in f32 they can compose back to a rotation up to ~1e-3 away
/// from `q` (the error grows as 1 / cos(middle angle)). When the f32 angles miss `q` by more
/// than rounding, they are computed again in f64, which keeps the error at the f32 rounding
/// of the written angles. Angles f32 gets right are kept, so that files written before stay
/// byte-for-byte the same.
fn euler_degrees(order: RotationOrder, q: Quat) -> [f32; 3] {
    let angles = order.from_quat(q);
    let back = order.to_quat(angles);
    let miss = (q - back).length().min((q + back).length());
    if miss <= 1e-6 {
        return angles.map(f32::to_degrees);
    }
    let euler = order.glam();
    let q = DQuat::from_xyzw(q.x.into(), q.y.into(), q.z.into(), q.w.into());
    let n = q.length();
    let q = if n.is_finite() && n > 0.0 { q / n } else { q };
    let (a, b, c) = q.to_euler(euler);
    [a, b, c].map(|r| r.to_degrees() as f32)
}

/// A length as written: it must be finite to read back.
fn finite(v: Vec3, joint: &str, what: &str) -> Result<Vec3> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::Unsupported(format!(
            "joint `{joint}`: {what} {v} is not finite (after unit conversion)"
        )))
    }
}

fn close_block(out: &mut String, depth: usize) {
    out.push_str(&"\t".repeat(depth));
    out.push_str("}\n");
}

/// A name is written as the rest of its `ROOT`/`JOINT` line, which the parser reads back
/// without leading blanks, trailing whitespace or an attached `{`: names that would change
/// on the way are refused rather than written wrong.
fn check_name(name: &str) -> Result<()> {
    let reads_back = !name.is_empty()
        && name != "}"
        && !name.contains('\n')
        && !name.starts_with([' ', '\t'])
        && !name.ends_with(|c: char| c.is_whitespace() || c == '{');
    if reads_back {
        Ok(())
    } else {
        Err(Error::Unsupported(format!(
            "joint name {name:?}: BVH cannot store an empty name, a line break, leading or \
             trailing whitespace or a trailing `{{`"
        )))
    }
}

fn check_depth_first(clip: &Clip) -> Result<()> {
    // In depth-first order, each joint's parent is on the path from the root to the joint
    // before it.
    let joints = &clip.skeleton.joints;
    let mut path: Vec<usize> = Vec::new();
    for (j, joint) in joints.iter().enumerate() {
        match joint.parent {
            None => path.clear(),
            Some(p) => {
                while path.last().is_some_and(|&t| t != p) {
                    path.pop();
                }
                if path.is_empty() {
                    return Err(Error::Unsupported(format!(
                        "joint `{}` is not in depth-first order; BVH stores joints depth-first",
                        joint.name
                    )));
                }
            }
        }
        path.push(j);
    }
    Ok(())
}

/// Writes BVH text to any writer.
pub fn write_bvh(clip: &Clip, scale_to_metres: f32, mut w: impl std::io::Write) -> Result<()> {
    let text = to_bvh_string(clip, scale_to_metres)?;
    w.write_all(text.as_bytes())
        .map_err(|e| Error::io("<writer>", e))
}

/// Writes a BVH file (to a temporary name, then renamed into place).
pub fn write_bvh_file(clip: &Clip, scale_to_metres: f32, path: &Path) -> Result<()> {
    let text = to_bvh_string(clip, scale_to_metres)?;
    crate::offline::write_atomically(path, text.as_bytes())
}
