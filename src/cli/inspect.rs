//! `footfall inspect FILE.bvh` (or a glTF file, or one of its animations `FILE.glb#Walk`).

use std::path::{Path, PathBuf};

use footfall::Result;
use footfall::offline::ImportOptions;
use footfall::offline::import::UnitSource;
use footfall::offline::import::import_named;

pub fn run(file: &Path, json: bool, scale: Option<f32>, rig: Option<PathBuf>) -> Result<()> {
    let options = ImportOptions {
        scale_to_metres: scale,
        rig_file: rig,
        ..Default::default()
    };
    let clips = import_named(file, &options)?;
    let c = &clips[0];
    // A glTF file's animations share its skeleton: the first is shown in full, every one
    // listed.
    let animations: Vec<serde_json::Value> = clips
        .iter()
        .map(|a| {
            serde_json::json!({
                "name": a.clip.name,
                "frames": a.clip.frames(),
                "fps": a.clip.fps(),
                "duration_s": a.clip.duration(),
                "root_path_m": a.root_motion.path_length(),
            })
        })
        .collect();
    let skel = &c.clip.skeleton;
    let speeds = c.root_motion.speeds();
    let (vmin, vmax) = speeds.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), &v| {
        (lo.min(v), hi.max(v))
    });
    let vmin = if vmin.is_finite() { vmin } else { 0.0 };
    let unit = match c.unit_source {
        UnitSource::Explicit => "explicit".to_string(),
        UnitSource::Guessed { unit } => unit.name().to_string(),
    };
    let legs: Vec<serde_json::Value> = c
        .rig
        .legs
        .iter()
        .map(|l| {
            let name = |j: usize| skel.joints[j].name.clone();
            serde_json::json!({
                "name": l.name,
                "side": l.side,
                "kind": l.kind,
                "chain": l.chain().into_iter().map(name).collect::<Vec<_>>(),
                "foot": name(l.ankle),
                "toe": l.toe.map(name),
                "heel_point": { "joint": name(l.heel.joint), "offset": l.heel.offset.to_array() },
                "toe_point": { "joint": name(l.toe_tip.joint), "offset": l.toe_tip.offset.to_array() },
                "foot_length_m": l.foot_length,
            })
        })
        .collect();
    if json {
        let v = serde_json::json!({
            "file": file.display().to_string(),
            "joints": skel.joint_count(),
            "end_sites": skel.end_sites.len(),
            "channels": skel.channel_count(),
            "frames": c.clip.frames(),
            "fps": c.clip.fps(),
            "duration_s": c.clip.duration(),
            "scale_to_metres": c.scale_to_metres,
            "unit": unit,
            "standing_height_m": c.standing_height,
            "legs": legs,
            "rig_file": c.rig_file.as_ref().map(|p| p.display().to_string()),
            "root_path_m": c.root_motion.path_length(),
            "speed_min_mps": vmin,
            "speed_max_mps": vmax,
            "clip": c.clip.name,
            "clips": animations,
            "in_place": c.in_place,
        });
        // Every number above comes from a parsed clip (the parser refuses NaN and
        // infinities, frame times and offsets are bounded).
        say!("{}", footfall::error::to_json_pretty(&v)?);
        return Ok(());
    }
    say!("{}", file.display());
    say!(
        "  skeleton   {} joints, {} end sites, {} channels",
        skel.joint_count(),
        skel.end_sites.len(),
        skel.channel_count()
    );
    for (j, joint) in skel.joints.iter().enumerate() {
        let depth = std::iter::successors(joint.parent, |&p| skel.joints[p].parent).count();
        let order = joint
            .rotation_order()
            .map(|o| o.name())
            .unwrap_or_else(|| "-".into());
        say!(
            "  {:3} {}{} ({} ch, {order})",
            j,
            "  ".repeat(depth),
            joint.name,
            joint.channels.len()
        );
    }
    say!(
        "  units      {unit}: {} m per unit (standing height {:.2} m)",
        c.scale_to_metres,
        c.standing_height
    );
    say!(
        "  motion     {} frames at {:.3} fps ({:.2} s)",
        c.clip.frames(),
        c.clip.fps(),
        c.clip.duration()
    );
    for l in &c.rig.legs {
        let chain: Vec<&str> = l
            .chain()
            .into_iter()
            .map(|j| skel.joints[j].name.as_str())
            .collect();
        say!(
            "  leg        {:12} {}  (foot length {:.3} m)",
            l.name,
            chain.join(" → "),
            l.foot_length
        );
    }
    say!(
        "  root path  {:.2} m, speed {:.2} to {:.2} m/s",
        c.root_motion.path_length(),
        vmin,
        vmax
    );
    if let Some(p) = c.in_place {
        say!(
            "  in place   walks on the spot: root motion made from the planted feet, {:.2} m/s over {:.2} m",
            p.speed,
            p.distance
        );
    }
    if clips.len() > 1 {
        say!("  {} clips (above: {}):", clips.len(), c.clip.name);
        for a in &clips {
            say!(
                "    {:28} {:5} frames at {:.0} fps ({:.2} s), root path {:.2} m",
                a.clip.name,
                a.clip.frames(),
                a.clip.fps(),
                a.clip.duration(),
                a.root_motion.path_length()
            );
        }
    }
    Ok(())
}
