//! A run's animation out to the tools artists use: every character's pose after IK, frame
//! by frame, as BVH and as glTF (`.glb`: the skeleton as nodes with a skin, one animation of
//! translation and rotation keys per joint, LINEAR, one key per frame).
//!
//! What is written is what the engine-integration pose output gives ([`Crowd::local_pose`](
//! crate::runtime::locomotion::Crowd::local_pose)) with the root joint placed in the world:
//! reading either file back and posing it gives the run's world joint positions
//! (`joints.csv`), to within float rounding. The glTF file carries no mesh yet: a skinned
//! character needs its source file's mesh (not kept in a database).

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use serde_json::json;

use crate::anim::rotation::Axis;
use crate::anim::{Channel, Clip, Joint, PoseColumns, Skeleton};
use crate::db::schema::SkeletonInfo;
use crate::error::{Error, Result};

use super::Recording;

/// A skeleton of the database as an animation skeleton: every joint rotates (ZXY, as BVH
/// writes it most often), the root and the joints whose translation the database animates
/// translate too.
pub fn skeleton_of(info: &SkeletonInfo) -> Skeleton {
    skeleton_with(info, false)
}

/// [`skeleton_of`], with every joint translating when `all_translate`.
fn skeleton_with(info: &SkeletonInfo, all_translate: bool) -> Skeleton {
    Skeleton {
        joints: info
            .joints
            .iter()
            .map(|j| {
                let mut channels = Vec::new();
                if all_translate || j.parent.is_none() || j.translated {
                    channels.extend([Axis::X, Axis::Y, Axis::Z].map(Channel::Position));
                }
                channels.extend([Axis::Z, Axis::X, Axis::Y].map(Channel::Rotation));
                Joint {
                    name: j.name.clone(),
                    parent: j.parent,
                    offset: Vec3::from_array(j.offset),
                    channels,
                }
            })
            .collect(),
        end_sites: Vec::new(),
    }
}

/// Character `c`'s recorded animation as a clip, on the skeleton of its first frame. A
/// character that moves between skeletons of one family (a clip and its mirror image: the
/// same joints, other rest offsets) gets every joint's translation as a channel, so each
/// frame keeps its own skeleton's lengths; another family is an error (a database that
/// mixes skeletons).
pub fn character_clip(rec: &Recording, skeletons: &[SkeletonInfo], c: usize) -> Result<Clip> {
    let n = rec.names.len();
    if rec.poses.is_empty() || n == 0 {
        return Err(Error::InvalidArgument(
            "the run kept no poses (`Output::export`)".into(),
        ));
    }
    let frames: Vec<&(usize, Vec<Quat>, Vec<Vec3>)> = rec.poses.iter().skip(c).step_by(n).collect();
    let s = frames[0].0;
    let info = skeletons
        .get(s)
        .ok_or_else(|| Error::InvalidArgument(format!("no skeleton {s}")))?;
    let mut several = false;
    for (f, p) in frames.iter().enumerate() {
        if p.0 != s {
            several = true;
            if !skeletons.get(p.0).is_some_and(|o| o.same_joints(info)) {
                return Err(Error::Unsupported(format!(
                    "character {} changes to another skeleton's joints at frame {f}: one animation holds one skeleton",
                    rec.names[c]
                )));
            }
        }
    }
    let skeleton = skeleton_with(info, several);
    let joints = skeleton.joint_count();
    let mut local = PoseColumns::identity(joints, frames.len());
    for (f, (_, rot, pos)) in frames.iter().enumerate() {
        for j in 0..joints.min(rot.len()) {
            local.set(j, f, rot[j], pos[j]);
        }
    }
    Ok(Clip {
        name: rec.names[c].clone(),
        skeleton,
        frame_time: rec.dt as f64,
        local,
    })
}

/// Writes every character's animation into `dir`: `<name>.bvh` and `<name>.glb` (skinned
/// with `character`'s meshes when given, else the skeleton alone). Returns the files
/// written.
pub fn write_animations(
    dir: &Path,
    rec: &Recording,
    skeletons: &[SkeletonInfo],
    character: Option<&SkinnedSource>,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut written = Vec::new();
    for c in 0..rec.names.len() {
        let clip = character_clip(rec, skeletons, c)?;
        let bvh = dir.join(format!("{}.bvh", clip.name));
        crate::offline::write_atomically(
            &bvh,
            crate::offline::bvh::to_bvh_string(&clip, 1.0)?.as_bytes(),
        )?;
        let glb = dir.join(format!("{}.glb", clip.name));
        let bytes = match character {
            Some(source) => source.animate(&clip)?,
            None => to_glb(&clip)?,
        };
        crate::offline::write_atomically(&glb, &bytes)?;
        written.extend([bvh, glb]);
    }
    Ok(written)
}

/// A clip as a binary glTF file: a node per joint (rest translation, no rotation), a skin
/// over them with the inverse bind matrices of the rest pose, and one animation (LINEAR
/// keys, one per frame: rotation for every joint, translation for the joints whose channels
/// translate).
pub fn to_glb(clip: &Clip) -> Result<Vec<u8>> {
    let skel = &clip.skeleton;
    let joints = skel.joint_count();
    let frames = clip.frames();
    if joints == 0 || frames == 0 {
        return Err(Error::InvalidArgument(format!(
            "{}: nothing to write ({joints} joints, {frames} frames)",
            clip.name
        )));
    }
    if rot_or_pos_not_finite(clip) {
        return Err(Error::NonFinite(format!("a pose of {}", clip.name)));
    }
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<serde_json::Value> = Vec::new();
    // (The binary chunk is padded by the container; each array starts on 4 bytes as
    // every value is an `f32`.)
    let mut accessors: Vec<serde_json::Value> = Vec::new();
    // One buffer view and accessor per array, 4-byte aligned.
    let mut push =
        |values: &[f32], kind: &str, count: usize, minmax: Option<(f32, f32)>| -> usize {
            let offset = bin.len();
            for v in values {
                bin.extend_from_slice(&v.to_le_bytes());
            }
            views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": values.len() * 4}));
            let mut a = json!({
                "bufferView": views.len() - 1,
                "componentType": 5126,
                "count": count,
                "type": kind,
            });
            if let Some((lo, hi)) = minmax {
                a["min"] = json!([lo]);
                a["max"] = json!([hi]);
            }
            accessors.push(a);
            accessors.len() - 1
        };
    // Rest pose: world matrices of the joints (translations only), for the bind matrices.
    let mut rest_world = vec![Mat4::IDENTITY; joints];
    for (j, joint) in skel.joints.iter().enumerate() {
        let local = Mat4::from_translation(joint.offset);
        rest_world[j] = match joint.parent {
            Some(p) => rest_world[p] * local,
            None => local,
        };
    }
    let ibm: Vec<f32> = rest_world
        .iter()
        .flat_map(|m| m.inverse().to_cols_array())
        .collect();
    let ibm_accessor = push(&ibm, "MAT4", joints, None);
    let times: Vec<f32> = (0..frames)
        .map(|f| (f as f64 * clip.frame_time) as f32)
        .collect();
    let end = *times.last().expect("frames > 0");
    let time_accessor = push(&times, "SCALAR", frames, Some((0.0, end)));
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (j, joint) in skel.joints.iter().enumerate() {
        let rot: Vec<f32> = (0..frames)
            .flat_map(|f| {
                let q = clip.local.rotation(j, f).normalize();
                q.to_array()
            })
            .collect();
        let a = push(&rot, "VEC4", frames, None);
        samplers.push(json!({"input": time_accessor, "output": a, "interpolation": "LINEAR"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": j, "path": "rotation"}}),
        );
        if joint.has_position_channels() {
            let pos: Vec<f32> = (0..frames)
                .flat_map(|f| clip.local.translation(j, f).to_array())
                .collect();
            let a = push(&pos, "VEC3", frames, None);
            samplers.push(json!({"input": time_accessor, "output": a, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": j, "path": "translation"}}));
        }
    }
    let nodes: Vec<serde_json::Value> = skel
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            let children: Vec<usize> = (0..joints)
                .filter(|&k| skel.joints[k].parent == Some(j))
                .collect();
            let mut n = json!({"name": joint.name, "translation": joint.offset.to_array()});
            if !children.is_empty() {
                n["children"] = json!(children);
            }
            n
        })
        .collect();
    let roots: Vec<usize> = (0..joints)
        .filter(|&j| skel.joints[j].parent.is_none())
        .collect();
    let doc = json!({
        "asset": {"version": "2.0", "generator": concat!("footfall ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": roots}],
        "nodes": nodes,
        "skins": [{"name": clip.name, "joints": (0..joints).collect::<Vec<_>>(), "inverseBindMatrices": ibm_accessor, "skeleton": roots[0]}],
        "animations": [{"name": clip.name, "samplers": samplers, "channels": channels}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    glb(&doc, &bin)
}

/// A binary glTF file of a document and its binary chunk (the `gltf` crate's container:
/// chunks padded to 4 bytes, lengths filled in).
fn glb(doc: &serde_json::Value, bin: &[u8]) -> Result<Vec<u8>> {
    let json = serde_json::to_vec(doc).expect("a glTF document serialises");
    gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: json.into(),
        bin: Some(bin.into()),
    }
    .to_vec()
    .map_err(|e| Error::Unsupported(format!("writing glTF: {e}")))
}

/// Whether some rotation or translation of the clip is not finite (glTF's JSON and
/// accessors would then hold NaN).
fn rot_or_pos_not_finite(clip: &Clip) -> bool {
    (0..clip.frames()).any(|f| {
        (0..clip.skeleton.joint_count()).any(|j| {
            !clip.local.rotation(j, f).is_finite() || !clip.local.translation(j, f).is_finite()
        })
    })
}

/// A source character (a self-contained `.glb`) to skin exported animations with: read
/// once, its document, binary chunk, joint nodes and the unit it imports with.
pub struct SkinnedSource {
    path: PathBuf,
    /// The file as read.
    bytes: Vec<u8>,
    doc: serde_json::Value,
    file: crate::offline::gltf::GltfAnimations,
    /// Metres per unit of the file (as `footfall` imports it).
    scale_to_metres: f32,
}

impl SkinnedSource {
    /// Reads `path` (with `ImportOptions::default()`'s unit guess, as a bake of it makes).
    pub fn read(path: &Path) -> Result<SkinnedSource> {
        let bad = |what: String| Error::InvalidArgument(format!("{}: {what}", path.display()));
        let file = crate::offline::gltf::read_gltf(path, None)?;
        if !file.direct {
            return Err(Error::Unsupported(format!(
                "{}: nodes between joints: the skinned export writes joint nodes only",
                path.display()
            )));
        }
        // The unit a bake of it guesses (before, and whatever, it makes of clips that walk on
        // the spot: not reconstructed here).
        let options = crate::offline::ImportOptions {
            reconstruct_in_place: false,
            ..Default::default()
        };
        let scale_to_metres = crate::offline::import_file(path, &options)?
            .first()
            .map_or(1.0, |c| c.scale_to_metres);
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let glb = gltf::binary::Glb::from_slice(&bytes)
            .map_err(|e| bad(format!("not a binary glTF file (.glb): {e}")))?;
        let doc = serde_json::from_slice(&glb.json).map_err(|e| bad(format!("JSON chunk: {e}")))?;
        Ok(SkinnedSource {
            path: path.to_path_buf(),
            bytes,
            doc,
            file,
            scale_to_metres,
        })
    }

    /// Metres per unit of the file, as it is imported.
    pub fn scale_to_metres(&self) -> f32 {
        self.scale_to_metres
    }

    /// Checks that the file has every joint of the database skeleton `info` (by name), so
    /// that a run on it can be skinned with the file's meshes.
    pub fn covers(&self, info: &SkeletonInfo) -> Result<()> {
        info.joints
            .iter()
            .try_for_each(|j| self.node_of(&j.name).map(drop))
    }

    /// The file's node of the joint named `name`.
    fn node_of(&self, name: &str) -> Result<usize> {
        let file = &self.file;
        file.skeleton
            .joints
            .iter()
            .position(|s| s.name == name)
            .map(|k| file.nodes[k])
            .ok_or_else(|| {
                Error::Unsupported(format!(
                    "{}: no joint named {name:?}: the database's characters are not this file's",
                    self.path.display()
                ))
            })
    }

    /// The source file's bytes, as read.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// The file's binary chunk (empty without one).
    fn bin(&self) -> Vec<u8> {
        gltf::binary::Glb::from_slice(&self.bytes)
            .ok()
            .and_then(|g| g.bin)
            .map(|b| b.into_owned())
            .unwrap_or_default()
    }

    /// The source file with its animations replaced by `clip` (see [`to_skinned_glb`]).
    pub fn animate(&self, clip: &Clip) -> Result<Vec<u8>> {
        to_skinned_glb(clip, self)
    }

    /// `clip`'s frames as the source file's joint nodes take them: each joint's node and,
    /// per frame, its local rotation and translation in the file's units under the file's
    /// own node transforms (the inverse of the import's folding).
    pub fn node_poses(&self, clip: &Clip) -> Result<NodePoses> {
        let (file, scale_to_metres) = (&self.file, self.scale_to_metres);
        let nodes: Vec<usize> = clip
            .skeleton
            .joints
            .iter()
            .map(|j| self.node_of(&j.name))
            .collect::<Result<_>>()?;
        let (above_scale, above_rot, above_t) = file.above.to_scale_rotation_translation();
        let s = above_scale.x * scale_to_metres;
        if !(s.is_finite() && s > 0.0) || rot_or_pos_not_finite(clip) {
            return Err(Error::NonFinite(format!("a pose of {}", clip.name)));
        }
        let (frames, joints) = (clip.frames(), nodes.len());
        let inv_above = above_rot.inverse();
        let mut rotations = Vec::with_capacity(frames * joints);
        let mut translations = Vec::with_capacity(frames * joints);
        for (j, joint) in clip.skeleton.joints.iter().enumerate() {
            for f in 0..frames {
                let (r, t) = (clip.local.rotation(j, f), clip.local.translation(j, f));
                // Metres back to the file's units, then out of the folded transform above.
                let (r, t) = if joint.parent.is_none() {
                    (
                        (inv_above * r).normalize(),
                        inv_above * (t / scale_to_metres - above_t) / above_scale.x,
                    )
                } else {
                    (r.normalize(), t / s)
                };
                rotations.push(r);
                translations.push(t);
            }
        }
        Ok(NodePoses {
            nodes,
            frames,
            rotations,
            translations,
        })
    }
}

/// A clip on a source file's joint nodes ([`SkinnedSource::node_poses`]).
pub struct NodePoses {
    /// The file's node index of each joint of the clip.
    pub nodes: Vec<usize>,
    /// Frames of the clip.
    pub frames: usize,
    rotations: Vec<Quat>,
    translations: Vec<Vec3>,
}

impl NodePoses {
    /// Joint `j`'s node rotation at frame `f`.
    pub fn rotation(&self, j: usize, f: usize) -> Quat {
        self.rotations[j * self.frames + f]
    }

    /// Joint `j`'s node translation at frame `f`, in the file's units.
    pub fn translation(&self, j: usize, f: usize) -> Vec3 {
        self.translations[j * self.frames + f]
    }
}

/// A clip as the character of a source `.glb` plays it: the source file (its meshes,
/// materials, skins and nodes) with its animations replaced by the clip's, keyed on the
/// source's joint nodes (matched by name), so it plays skinned in any glTF viewer. The clip
/// is in metres; the file gets its own units and its node transforms back.
fn to_skinned_glb(clip: &Clip, source: &SkinnedSource) -> Result<Vec<u8>> {
    let unsupported =
        |what: String| Error::Unsupported(format!("{}: {what}", source.path.display()));
    let poses = source.node_poses(clip)?;
    let (mut doc, mut bin) = (source.doc.clone(), source.bin());
    let frames = clip.frames();
    let mut views = doc["bufferViews"].as_array().cloned().unwrap_or_default();
    let mut accessors = doc["accessors"].as_array().cloned().unwrap_or_default();
    let mut push = |values: &[f32],
                    kind: &str,
                    count: usize,
                    minmax: Option<(f32, f32)>|
     -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let offset = bin.len();
        for v in values {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": values.len() * 4}));
        let mut a = json!({"bufferView": views.len() - 1, "componentType": 5126, "count": count, "type": kind});
        if let Some((lo, hi)) = minmax {
            a["min"] = json!([lo]);
            a["max"] = json!([hi]);
        }
        accessors.push(a);
        accessors.len() - 1
    };
    let times: Vec<f32> = (0..frames)
        .map(|f| (f as f64 * clip.frame_time) as f32)
        .collect();
    let end = *times.last().unwrap_or(&0.0);
    let input = push(&times, "SCALAR", frames, Some((0.0, end)));
    let (mut samplers, mut channels) = (Vec::new(), Vec::new());
    for (j, &node) in poses.nodes.iter().enumerate() {
        let (mut rot, mut pos) = (
            Vec::with_capacity(4 * frames),
            Vec::with_capacity(3 * frames),
        );
        for f in 0..frames {
            rot.extend(poses.rotation(j, f).to_array());
            pos.extend(poses.translation(j, f).to_array());
        }
        let a = push(&rot, "VEC4", frames, None);
        samplers.push(json!({"input": input, "output": a, "interpolation": "LINEAR"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "rotation"}}),
        );
        let a = push(&pos, "VEC3", frames, None);
        samplers.push(json!({"input": input, "output": a, "interpolation": "LINEAR"}));
        channels.push(
            json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": "translation"}}),
        );
    }
    doc["bufferViews"] = json!(views);
    doc["accessors"] = json!(accessors);
    doc["animations"] = json!([{"name": clip.name, "samplers": samplers, "channels": channels}]);
    match doc["buffers"].as_array_mut().and_then(|b| b.first_mut()) {
        Some(b) if b.get("uri").is_none() => b["byteLength"] = json!(bin.len()),
        _ => {
            return Err(unsupported(
                "its first buffer is not the binary chunk: only self-contained .glb files".into(),
            ));
        }
    }
    glb(&doc, &bin)
}
