//! glTF 2.0 import (`.glb`, and `.gltf` with embedded or external buffers): the skeleton
//! of a skin and every animation of the file, sampled into clips named `file#animation`.
//!
//! * **Skeleton.** The joints of the file's first skin, parents first, each joint's parent
//!   the nearest ancestor node that is a joint too. Rest translations and rotations are the
//!   nodes' own; the transforms of the nodes above the skeleton (an armature's scale and
//!   axis conversion: centimetre or Z-up sources) are folded into the root joint, their
//!   uniform scale into every translation, so the clip is in the glTF scene's metres, Y up.
//!   Nodes between two joints must not be animated; their static transforms are folded
//!   into the child joint.
//! * **Animations.** One clip per animation, sampled at the keyframe rate (the most common
//!   interval between keys, rounded to whole frames per second) or at
//!   [`ImportOptions::sample_fps`]; LINEAR, STEP and CUBICSPLINE samplers of translation
//!   and rotation (slerp for LINEAR rotations). Scale keys must stay uniform and near 1 (a
//!   skeleton's lengths do not animate), and morph weights are ignored.
//! * **Units.** glTF is in metres, but assets often are not once their node scales are
//!   applied: without [`ImportOptions::scale_to_metres`] the standing height picks the
//!   power of ten (1/100 to 100) that makes it plausible ([`Unit::GltfScaled`]).

use std::path::Path;

use glam::{Mat4, Quat, Vec3};

use crate::anim::rotation::Axis;
use crate::anim::{Channel, Clip, Joint, PoseColumns, Skeleton};
use crate::error::{Error, Result};
use crate::offline::import::{ImportOptions, ImportedClip, import_clip_among};
use crate::offline::rig_detect::find_rig_file;
use crate::offline::units::Unit;

/// Frame rates a keyframe rate is rounded to at most (and at least 1).
const MAX_FPS: f32 = 1000.0;

fn bad(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::InvalidArgument(format!("{}: {what}", path.display()))
}

fn unsupported(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::Unsupported(format!("{}: {what}", path.display()))
}

/// Whether `path` names a glTF file (`.glb` or `.gltf`, any case).
pub fn is_gltf(path: &Path) -> bool {
    path.extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("glb") || x.eq_ignore_ascii_case("gltf"))
}

/// A glTF file's skeleton and animations, in the file's units after its node transforms.
#[derive(Debug, Clone)]
pub struct GltfAnimations {
    /// The skeleton (joints parents first; offsets are the rest translations).
    pub skeleton: Skeleton,
    /// Per joint (in skeleton order) the glTF node it came from.
    pub nodes: Vec<usize>,
    /// The transform of the nodes above the skeleton, folded into the root joint.
    pub above: Mat4,
    /// Whether every joint but the root is its parent joint's child node (no node folded
    /// in between).
    pub direct: bool,
    /// One clip per animation, named `file#animation`.
    pub clips: Vec<Clip>,
}

/// Reads the file's buffers: the binary chunk of a `.glb`, `data:` URIs, files beside it.
fn buffers(path: &Path, gltf: &gltf::Gltf) -> Result<Vec<Vec<u8>>> {
    use base64::Engine as _;
    let dir = path.parent().unwrap_or(Path::new("."));
    gltf.document
        .buffers()
        .map(|b| {
            let data = match b.source() {
                gltf::buffer::Source::Bin => gltf
                    .blob
                    .clone()
                    .ok_or_else(|| bad(path, "a buffer refers to a binary chunk the file lacks"))?,
                gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                    let (_, payload) = uri
                        .split_once(";base64,")
                        .ok_or_else(|| unsupported(path, "a data URI that is not base64"))?;
                    base64::engine::general_purpose::STANDARD
                        .decode(payload)
                        .map_err(|e| bad(path, format!("buffer {}: {e}", b.index())))?
                }
                gltf::buffer::Source::Uri(uri) => {
                    let file = dir.join(uri);
                    std::fs::read(&file).map_err(|e| Error::io(&file, e))?
                }
            };
            if data.len() < b.length() {
                return Err(bad(
                    path,
                    format!(
                        "buffer {} holds {} bytes, the file says {}",
                        b.index(),
                        data.len(),
                        b.length()
                    ),
                ));
            }
            Ok(data)
        })
        .collect()
}

/// A sampler's keys: times, and values (`stride` floats per key; 3 × that for CUBICSPLINE).
struct Track {
    times: Vec<f32>,
    values: Vec<f32>,
    stride: usize,
    interpolation: gltf::animation::Interpolation,
}

impl Track {
    /// The value at time `t` (clamped to the keys).
    fn sample(&self, t: f32, out: &mut [f32]) {
        use gltf::animation::Interpolation as I;
        let n = self.times.len();
        let s = self.stride;
        let value = |k: usize| -> &[f32] {
            match self.interpolation {
                I::CubicSpline => &self.values[(3 * k + 1) * s..(3 * k + 2) * s],
                _ => &self.values[k * s..(k + 1) * s],
            }
        };
        if n == 1 || t <= self.times[0] {
            out.copy_from_slice(value(0));
            return;
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(value(n - 1));
            return;
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = if dt > 0.0 { (t - t0) / dt } else { 0.0 };
        match self.interpolation {
            I::Step => out.copy_from_slice(value(k)),
            I::Linear => {
                let (a, b) = (value(k), value(k + 1));
                if s == 4 {
                    let qa = Quat::from_slice(a);
                    let mut qb = Quat::from_slice(b);
                    if qa.dot(qb) < 0.0 {
                        qb = -qb;
                    }
                    out.copy_from_slice(&qa.slerp(qb, u).to_array());
                } else {
                    for i in 0..s {
                        out[i] = a[i] + (b[i] - a[i]) * u;
                    }
                }
            }
            I::CubicSpline => {
                let (u2, u3) = (u * u, u * u * u);
                let p0 = value(k);
                let p1 = value(k + 1);
                let m0 = &self.values[(3 * k + 2) * s..(3 * k + 3) * s];
                let m1 = &self.values[(3 * (k + 1)) * s..(3 * (k + 1) + 1) * s];
                for i in 0..s {
                    out[i] = (2.0 * u3 - 3.0 * u2 + 1.0) * p0[i]
                        + (u3 - 2.0 * u2 + u) * dt * m0[i]
                        + (-2.0 * u3 + 3.0 * u2) * p1[i]
                        + (u3 - u2) * dt * m1[i];
                }
            }
        }
    }
}

/// Reads a channel's sampler into a track; `None` for a sampler without keys.
fn track(
    path: &Path,
    channel: &gltf::animation::Channel,
    data: &[Vec<u8>],
) -> Result<Option<Track>> {
    use gltf::animation::util::ReadOutputs;
    let reader = channel.reader(|b| data.get(b.index()).map(|d| &d[..]));
    let times: Vec<f32> = reader
        .read_inputs()
        .ok_or_else(|| bad(path, "an animation sampler without key times"))?
        .collect();
    if times.is_empty() {
        return Ok(None);
    }
    if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
        return Err(bad(
            path,
            "animation key times are not finite and increasing",
        ));
    }
    let outputs = reader
        .read_outputs()
        .ok_or_else(|| bad(path, "an animation sampler without values"))?;
    let (values, stride): (Vec<f32>, usize) = match outputs {
        ReadOutputs::Translations(v) => (v.flatten().collect(), 3),
        ReadOutputs::Scales(v) => (v.flatten().collect(), 3),
        ReadOutputs::Rotations(r) => (r.into_f32().flatten().collect(), 4),
        ReadOutputs::MorphTargetWeights(_) => return Ok(None),
    };
    let interpolation = channel.sampler().interpolation();
    let per_key = if interpolation == gltf::animation::Interpolation::CubicSpline {
        3 * stride
    } else {
        stride
    };
    if values.len() != times.len() * per_key || values.iter().any(|v| !v.is_finite()) {
        return Err(bad(
            path,
            format!(
                "animation {:?}: {} values for {} keys, or values that are not finite",
                channel.animation().name().unwrap_or(""),
                values.len(),
                times.len()
            ),
        ));
    }
    Ok(Some(Track {
        times,
        values,
        stride,
        interpolation,
    }))
}

/// The most common interval between keys of `tracks`, as whole frames per second.
fn keyframe_rate(tracks: &[&Track]) -> f32 {
    let mut dts: Vec<f32> = tracks
        .iter()
        .flat_map(|t| t.times.windows(2).map(|w| w[1] - w[0]))
        .filter(|&d| d > 1e-6)
        .collect();
    if dts.is_empty() {
        return 30.0;
    }
    dts.sort_by(f32::total_cmp);
    let dt = dts[dts.len() / 2];
    (1.0 / dt).round().clamp(1.0, MAX_FPS)
}

/// Uniform scale of a transform, or `None` when its axes are scaled differently.
fn uniform_scale(scale: Vec3) -> Option<f32> {
    let s = scale.x;
    let same = |v: f32| (v - s).abs() <= 1e-3 * s.abs().max(1e-12);
    (s > 0.0 && same(scale.y) && same(scale.z)).then_some(s)
}

/// Reads a glTF file's skeleton and animations (the first skin's joints).
pub fn read_gltf(path: &Path, sample_fps: Option<f32>) -> Result<GltfAnimations> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let gltf =
        gltf::Gltf::from_slice(&bytes).map_err(|e| bad(path, format!("not glTF 2.0: {e}")))?;
    let data = buffers(path, &gltf)?;
    let doc = &gltf.document;
    let stem = path
        .file_stem()
        .map_or_else(|| "gltf".to_string(), |s| s.to_string_lossy().into_owned());
    let skin = doc
        .skins()
        .next()
        .ok_or_else(|| unsupported(path, "no skin: footfall animates skinned characters"))?;
    let nodes = doc.nodes().count();
    let mut parent = vec![None; nodes];
    for n in doc.nodes() {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let node = |i: usize| doc.nodes().nth(i).expect("node index in range");
    let local: Vec<Mat4> = doc
        .nodes()
        .map(|n| Mat4::from_cols_array_2d(&n.transform().matrix()))
        .collect();
    let is_joint: Vec<bool> = {
        let mut v = vec![false; nodes];
        for j in skin.joints() {
            v[j.index()] = true;
        }
        v
    };
    // Each joint's parent joint, and the static transform of the nodes in between.
    let mut joint_parent = vec![None; nodes];
    let mut between = vec![Mat4::IDENTITY; nodes];
    for j in skin.joints() {
        let mut m = Mat4::IDENTITY;
        let mut p = parent[j.index()];
        while let Some(i) = p {
            if is_joint[i] {
                joint_parent[j.index()] = Some(i);
                break;
            }
            m = local[i] * m;
            p = parent[i];
        }
        between[j.index()] = m;
    }
    let roots: Vec<usize> = skin
        .joints()
        .map(|j| j.index())
        .filter(|&j| joint_parent[j].is_none())
        .collect();
    let [root] = roots[..] else {
        return Err(unsupported(
            path,
            format!(
                "the skin has {} root joints ({}); footfall needs one skeleton root",
                roots.len(),
                roots
                    .iter()
                    .map(|&r| node(r).name().unwrap_or("?").to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    };
    // Parents first: depth first from the root, children in node order.
    let mut order = vec![root];
    let mut i = 0;
    while i < order.len() {
        let n = order[i];
        let mut kids: Vec<usize> = skin
            .joints()
            .map(|j| j.index())
            .filter(|&j| joint_parent[j] == Some(n))
            .collect();
        kids.sort_unstable();
        order.splice(i + 1..i + 1, kids);
        i += 1;
    }
    let index_of = |n: usize| order.iter().position(|&o| o == n);
    // The transform above the skeleton, folded into the root; its scale into every length.
    let above = between[root];
    let (above_scale, above_rot, above_t) = above.to_scale_rotation_translation();
    let scale = uniform_scale(above_scale).ok_or_else(|| {
        unsupported(
            path,
            format!("the nodes above the skeleton scale its axes differently ({above_scale})"),
        )
    })?;
    for &j in &order[1..] {
        let (s, _, _) = between[j].to_scale_rotation_translation();
        if uniform_scale(s).is_none_or(|s| (s - 1.0).abs() > 1e-3) {
            return Err(unsupported(
                path,
                format!(
                    "a scaled node above joint {:?}",
                    node(j).name().unwrap_or("?")
                ),
            ));
        }
    }
    let rest: Vec<(Vec3, Quat)> = order
        .iter()
        .map(|&n| {
            let (t, r, s) = node(n).transform().decomposed();
            if uniform_scale(Vec3::from(s)).is_none_or(|s| (s - 1.0).abs() > 1e-3) {
                return Err(unsupported(
                    path,
                    format!(
                        "joint {:?} is scaled ({s:?}): a skeleton's lengths must not scale",
                        node(n).name().unwrap_or("?")
                    ),
                ));
            }
            Ok((Vec3::from(t), Quat::from_array(r).normalize()))
        })
        .collect::<Result<_>>()?;
    // A joint's local transform in the folded skeleton (lengths in the scene's units).
    let fold = |k: usize, t: Vec3, r: Quat| -> (Vec3, Quat) {
        let n = order[k];
        if k == 0 {
            (above_t + above_rot * (t * scale), above_rot * r)
        } else {
            let (_, br, bt) = between[n].to_scale_rotation_translation();
            ((bt + br * t) * scale, br * r)
        }
    };
    let mut animated_translation = vec![false; order.len()];
    let mut tracks_of: Vec<Vec<(usize, gltf::animation::Property, Track)>> = Vec::new();
    for a in doc.animations() {
        let mut tracks = Vec::new();
        for c in a.channels() {
            let target = c.target().node().index();
            let property = c.target().property();
            let Some(t) = track(path, &c, &data)? else {
                continue;
            };
            match index_of(target) {
                Some(k) => {
                    if property == gltf::animation::Property::Translation {
                        animated_translation[k] = true;
                    }
                    tracks.push((k, property, t));
                }
                None if is_joint[target]
                    || parent[target].is_some_and(|_| {
                        order.iter().any(|&o| {
                            let mut p = parent[o];
                            while let Some(i) = p {
                                if i == target {
                                    return true;
                                }
                                p = parent[i];
                            }
                            false
                        })
                    }) =>
                {
                    return Err(unsupported(
                        path,
                        format!(
                            "animation {:?} moves node {:?} above or between the joints",
                            a.name().unwrap_or(""),
                            node(target).name().unwrap_or("?")
                        ),
                    ));
                }
                // A node that is not part of the skeleton (a prop, a camera): ignored.
                None => {}
            }
        }
        tracks_of.push(tracks);
    }
    let joints: Vec<Joint> = order
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let (t, _) = fold(k, rest[k].0, rest[k].1);
            let mut channels = Vec::new();
            if k == 0 || animated_translation[k] {
                channels.extend([Axis::X, Axis::Y, Axis::Z].map(Channel::Position));
            }
            channels.extend([Axis::Z, Axis::X, Axis::Y].map(Channel::Rotation));
            Joint {
                name: node(n)
                    .name()
                    .map_or_else(|| format!("node{n}"), String::from),
                parent: joint_parent[n].and_then(index_of),
                offset: t,
                channels,
            }
        })
        .collect();
    let skeleton = Skeleton {
        joints,
        end_sites: Vec::new(),
    };
    let mut clips = Vec::new();
    for (a, tracks) in doc.animations().zip(&tracks_of) {
        let name = format!(
            "{stem}#{}",
            a.name()
                .map_or_else(|| format!("animation{}", a.index()), String::from)
        );
        let all: Vec<&Track> = tracks.iter().map(|(_, _, t)| t).collect();
        let fps = match sample_fps {
            Some(f) if f.is_finite() && f > 0.0 => f.min(MAX_FPS),
            Some(f) => return Err(bad(path, format!("sample rate {f} frames per second"))),
            None => keyframe_rate(&all),
        };
        let end = all
            .iter()
            .map(|t| *t.times.last().expect("keys"))
            .fold(0.0f32, f32::max);
        let start = all.iter().map(|t| t.times[0]).fold(end, f32::min);
        let frames = ((end - start) * fps).round() as usize + 1;
        let mut local = PoseColumns::identity(order.len(), frames);
        let mut value = [0.0f32; 4];
        for f in 0..frames {
            let t = start + f as f32 / fps;
            let mut pose: Vec<(Vec3, Quat)> = rest.clone();
            for (k, property, track) in tracks {
                match property {
                    gltf::animation::Property::Translation => {
                        track.sample(t, &mut value[..3]);
                        pose[*k].0 = Vec3::from_slice(&value[..3]);
                    }
                    gltf::animation::Property::Rotation => {
                        track.sample(t, &mut value);
                        pose[*k].1 = Quat::from_array(value).normalize();
                    }
                    gltf::animation::Property::Scale => {
                        track.sample(t, &mut value[..3]);
                        let s = Vec3::from_slice(&value[..3]);
                        if uniform_scale(s).is_none_or(|s| (s - 1.0).abs() > 1e-2) {
                            return Err(unsupported(
                                path,
                                format!(
                                    "{name}: joint {:?} scales to {s} at {t:.3} s (a skeleton's lengths do not animate)",
                                    skeleton.joints[*k].name
                                ),
                            ));
                        }
                    }
                    gltf::animation::Property::MorphTargetWeights => {}
                }
            }
            for (k, &(t, r)) in pose.iter().enumerate() {
                let (t, r) = fold(k, t, r);
                local.set(k, f, r, t);
            }
        }
        clips.push(Clip {
            name,
            skeleton: skeleton.clone(),
            frame_time: 1.0 / fps as f64,
            local,
        });
    }
    if clips.is_empty() {
        return Err(unsupported(path, "no animations"));
    }
    let direct = order[1..].iter().all(|&j| between[j] == Mat4::IDENTITY);
    Ok(GltfAnimations {
        skeleton,
        nodes: order,
        above,
        direct,
        clips,
    })
}

/// Imports every animation of a glTF file as a clip (in metres, with its legs and root
/// motion): the skeleton and animations of [`read_gltf`], then the same import as a BVH
/// clip's (rig file beside the file, or leg detection; the unit among [`Unit::GLTF`]).
pub fn import_gltf(path: &Path, options: &ImportOptions) -> Result<Vec<ImportedClip>> {
    let file = read_gltf(path, options.sample_fps)?;
    let rig_file = options.rig_file.clone().or_else(|| find_rig_file(path));
    file.clips
        .into_iter()
        .map(|clip| {
            let source = format!(
                "{}#{}",
                path.display(),
                clip.name.rsplit('#').next().unwrap_or("")
            );
            import_clip_among(clip, &source, rig_file.clone(), options, &Unit::GLTF)
        })
        .collect()
}
