//! `footfall bake`, `footfall inspect DB.ffdb`, `footfall export-features`.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use footfall::Result;
use footfall::db::Database;
use footfall::db::format::frame_flags;
use footfall::offline::bake::{BakeConfig, bake_file, collect_inputs};

pub fn bake(
    out: &Path,
    config: Option<&Path>,
    inputs: &[PathBuf],
    scale: Option<f32>,
    rig: Option<PathBuf>,
    json: bool,
) -> Result<()> {
    let mut config = match config {
        Some(p) => BakeConfig::read(p)?,
        None => BakeConfig::default(),
    };
    // The command line's import flags win over the configuration file's.
    config.scale_to_metres = scale.or(config.scale_to_metres);
    config.rig_file = rig.or(config.rig_file);
    let files = collect_inputs(inputs)?;
    let given: Vec<&Path> = files.iter().map(|p| p.as_path()).collect();
    footfall::offline::refuse_overwriting_input(out, &given)?;
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("baking {bar:40} {pos}/{len} clips {elapsed}")
            .expect("template"),
    );
    let started = std::time::Instant::now();
    let report = bake_file(inputs, out, &config, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    if json {
        return super::print_json(&serde_json::json!({
            "out": out.display().to_string(),
            "clips": report.clips,
            "frames": report.frames,
            "dims": report.dims,
            "bytes": report.bytes,
            "seconds": seconds,
            "max_pose_error_mm": report.max_pose_error * 1000.0,
        }));
    }
    say!(
        "baked {}, {}, {} feature dimensions into {} ({:.1} MB, {:.0} bytes per frame) in {:.2} s",
        super::count(report.clips, "clip"),
        super::count(report.frames, "frame"),
        report.dims,
        out.display(),
        report.bytes as f64 / 1e6,
        report.bytes as f64 / report.frames.max(1) as f64,
        seconds
    );
    say!(
        "stored poses are within {:.3} mm of the originals",
        report.max_pose_error * 1000.0
    );
    Ok(())
}

/// Whether `path` starts with the database magic.
pub fn is_database(path: &Path) -> bool {
    // By name too: a database whose first bytes are damaged is still inspected as one (and
    // said to be damaged), not parsed as BVH text.
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("ffdb"))
    {
        return true;
    }
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
        .is_ok_and(|_| magic == footfall::db::format::MAGIC)
}

fn stats(col: &[f32]) -> (f32, f32, f32, f32) {
    if col.is_empty() {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let n = col.len() as f64;
    let mean = col.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = col.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    let (lo, hi) = col
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    (mean as f32, var.sqrt() as f32, lo, hi)
}

pub fn inspect(path: &Path, json: bool, verify: bool) -> Result<()> {
    let db = Database::open(path)?;
    if verify {
        db.verify()?;
    }
    let s = db.schema();
    let frames = db.frames();
    let flags = &db.frame_flags()[..frames];
    let transition = flags
        .iter()
        .filter(|f| **f & frame_flags::TRANSITION_ALLOWED != 0)
        .count();
    let per_frame = |b: usize| b as f64 / frames.max(1) as f64;
    let features: Vec<serde_json::Value> = (0..db.dims())
        .map(|d| {
            let column: Vec<f32> = (0..frames).map(|f| db.features().get(f, d)).collect();
            let (mean, std, min, max) = stats(&column);
            footfall::error::check_finite(
                [mean, std, min, max].map(|v| (s.columns[d].as_str(), v as f64)),
            )?;
            Ok(serde_json::json!({ "name": s.columns[d], "mean": mean, "std": std, "min": min, "max": max }))
        })
        .collect::<Result<_>>()?;
    let sections: Vec<serde_json::Value> = db
        .section_sizes()
        .into_iter()
        .map(|(k, b)| serde_json::json!({ "name": k.name(), "bytes": b, "bytes_per_frame": per_frame(b) }))
        .collect();
    if json {
        let v = serde_json::json!({
            "file": path.display().to_string(),
            "bytes": db.byte_len(),
            "bytes_per_frame": per_frame(db.byte_len()),
            "frames": frames,
            "clips": db.clip_count(),
            "strides": db.strides().len(),
            "legs": s.legs,
            "dims": db.dims(),
            "skeletons": s.skeletons.len(),
            "tags": s.tags,
            "distances": s.distances,
            "times": s.times,
            "groups": s.groups,
            "features": features,
            "sections": sections,
            "transition_allowed_frames": transition,
            "pose_max_error_m": s.poses.max_position_error,
            "verified": verify,
        });
        // Every number above is finite (the feature statistics checked, an empty column's
        // zero, sizes per frame of at least one frame).
        footfall::error::check_finite([("pose_max_error_m", s.poses.max_position_error as f64)])?;
        say!("{}", footfall::error::to_json_pretty(&v)?);
        return Ok(());
    }
    say!(
        "{}: footfall database, {:.1} MB",
        path.display(),
        db.byte_len() as f64 / 1e6
    );
    say!(
        "  {} frames in {} clips ({} skeletons), {} strides, {} legs ({})",
        frames,
        db.clip_count(),
        s.skeletons.len(),
        db.strides().len(),
        db.legs(),
        s.legs.join(", ")
    );
    say!(
        "  {} feature dimensions; distance samples {:?} m, time samples {:?} s",
        db.dims(),
        s.distances,
        s.times
    );
    say!(
        "  transition allowed on {transition} frames; {} tags",
        s.tags.len()
    );
    say!(
        "  poses: {} within {:.3} mm",
        s.poses.rotation_encoding,
        s.poses.max_position_error * 1000.0
    );
    say!("  sections:");
    for (k, b) in db.section_sizes() {
        say!(
            "    {:14} {:>12} bytes  {:>8.1} bytes/frame",
            k.name(),
            b,
            b as f64 / frames as f64
        );
    }
    say!("  feature groups:");
    for g in &s.groups {
        say!(
            "    {:20} dims {:3}..{:<3} weight {:.2} (multiplier {}), scale {:.4}",
            g.name,
            g.start,
            g.end,
            g.folded_weight,
            g.default_multiplier,
            g.scale
        );
    }
    if verify {
        say!("  all checksums verified");
    }
    Ok(())
}

/// Writes the feature matrix (frames × dims, float32, C order) as `.npy`, with a sidecar
/// `.json` naming the columns and mapping frames to clips.
pub fn export_features(path: &Path, out: &Path, json: bool) -> Result<()> {
    footfall::offline::refuse_overwriting_input(out, &[path])?;
    footfall::offline::refuse_overwriting_input(&out.with_extension("json"), &[path])?;
    let db = Database::open(path)?;
    let (frames, dims) = (db.frames(), db.dims());
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({frames}, {dims}), }}");
    // Magic (6) + version (2) + length (2) + header + newline, padded to 64 bytes.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + frames * dims * 4);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    let mut row = vec![0.0f32; dims];
    for f in 0..frames {
        db.frame_features(f, &mut row);
        for v in &row {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    footfall::offline::write_atomically(out, &bytes)?;
    let s = db.schema();
    let clips: Vec<serde_json::Value> = db
        .clips()
        .iter()
        .map(|c| {
            serde_json::json!({
                "name": s.clip_names[c.name.get() as usize],
                "first_frame": c.first_frame.get(),
                "frames": c.frames.get(),
                "fps": c.fps.get(),
            })
        })
        .collect();
    let meta = serde_json::json!({
        "database": path.display().to_string(),
        "shape": [frames, dims],
        "columns": s.columns,
        "groups": s.groups,
        "default_multipliers": s.default_multipliers(),
        "cost": "sum over d of multiplier[d] * (feature[frame, d] - query[d])^2",
        "frame_to_clip": "frame f belongs to the clip with first_frame <= f < first_frame + frames; its local frame is f - first_frame",
        "clips": clips,
    });
    let json_path = out.with_extension("json");
    let mut text = serde_json::to_vec_pretty(&meta).expect("json");
    text.push(b'\n');
    footfall::offline::write_atomically(&json_path, &text)?;
    if json {
        return super::print_json(&serde_json::json!({
            "npy": out.display().to_string(),
            "json": json_path.display().to_string(),
            "frames": frames,
            "dims": dims,
        }));
    }
    say!(
        "wrote {} ({frames} × {dims} float32) and {}",
        out.display(),
        json_path.display()
    );
    let _ = std::io::stdout().flush();
    Ok(())
}
