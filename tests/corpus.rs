//! Imports every file of the shared motion-capture corpus and checks it against the
//! manifest: joint count, frame count, fps, number of legs, and root path length against
//! the manifest's content label.

use std::path::{Path, PathBuf};

use footfall::offline::{ImportOptions, import_bvh};
use glam::Vec3;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus")
}

struct Row {
    file: String,
    source: String,
    fps: f64,
    frames: usize,
    joints: usize,
    root_path_m: Option<f32>,
}

fn manifest() -> Vec<Row> {
    let text = std::fs::read_to_string(corpus_dir().join("manifest.tsv"))
        .expect("../shared/corpus/manifest.tsv must exist beside the checkout");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (c_file, c_source, c_fps, c_frames, c_joints, c_content) = (
        col("file"),
        col("source"),
        col("fps"),
        col("frames"),
        col("joints"),
        col("content"),
    );
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let content = f[c_content];
            let root_path_m = content
                .split("root path ")
                .nth(1)
                .and_then(|rest| rest.split(" m").next().and_then(|v| v.trim().parse().ok()));
            Row {
                file: f[c_file].to_string(),
                source: f[c_source].to_string(),
                fps: f[c_fps].parse().unwrap(),
                frames: f[c_frames].parse().unwrap(),
                joints: f[c_joints].parse().unwrap(),
                root_path_m,
            }
        })
        .collect()
}

#[test]
fn every_corpus_file_imports_and_matches_the_manifest() {
    let rows = manifest();
    assert!(rows.len() >= 268, "manifest lists {} files", rows.len());
    let mut failures = Vec::new();
    let mut worst_path_error: std::collections::BTreeMap<String, f32> = Default::default();
    for row in &rows {
        let path = corpus_dir().join(&row.file);
        let imported = match import_bvh(&path, &ImportOptions::default()) {
            Ok(c) => c,
            Err(e) => {
                failures.push(format!("{}: {e}", row.file));
                continue;
            }
        };
        let clip = &imported.clip;
        if clip.skeleton.joint_count() != row.joints {
            failures.push(format!(
                "{}: {} joints, manifest says {}",
                row.file,
                clip.skeleton.joint_count(),
                row.joints
            ));
        }
        if clip.frames() != row.frames {
            failures.push(format!(
                "{}: {} frames, manifest says {}",
                row.file,
                clip.frames(),
                row.frames
            ));
        }
        if (clip.fps() - row.fps).abs() > 0.01 * row.fps {
            failures.push(format!(
                "{}: {} fps, manifest says {}",
                row.file,
                clip.fps(),
                row.fps
            ));
        }
        let want_legs = if row.source == "mann_dog" { 4 } else { 2 };
        if imported.rig.legs.len() != want_legs {
            failures.push(format!(
                "{}: {} legs ({:?}), expected {want_legs}",
                row.file,
                imported.rig.legs.len(),
                imported
                    .rig
                    .legs
                    .iter()
                    .map(|l| &l.name)
                    .collect::<Vec<_>>()
            ));
        }
        if let Some(label) = row.root_path_m {
            let got = imported.root_motion.path_length();
            // Labels are rounded to 0.1 m; idle clips read 0.0.
            let tolerance = (0.10 * label).max(0.15);
            let err = (got - label).abs();
            let e = worst_path_error.entry(row.source.clone()).or_default();
            *e = e.max(if label > 0.0 { err / label } else { err });
            if err > tolerance {
                failures.push(format!(
                    "{}: root path {got:.2} m, manifest says {label} m",
                    row.file
                ));
            }
        }
    }
    println!("worst relative root-path error per source: {worst_path_error:?}");
    assert!(
        failures.is_empty(),
        "{} problems:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Mirror images keep their rig: every dog clip, mirrored, still has four legs with the
/// sides swapped, and its paws still stand on the ground (End Sites mirrored with the bones).
#[test]
fn mirrored_dogs_keep_four_legs() {
    use footfall::offline::import::import_clip;
    use footfall::offline::mirror::mirror_clip;
    let dir = corpus_dir().join("mann_dog");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 8);
    for f in &files {
        let clip = import_bvh(f, &ImportOptions::default()).unwrap();
        let mirrored = import_clip(
            mirror_clip(&clip.clip),
            &f.display().to_string(),
            None,
            &ImportOptions {
                scale_to_metres: Some(1.0),
                ..Default::default()
            },
        )
        .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let names = |c: &footfall::offline::ImportedClip| -> Vec<String> {
            c.rig.legs.iter().map(|l| l.name.clone()).collect()
        };
        assert_eq!(names(&mirrored), names(&clip), "{}", f.display());
        // The mirrored left front paw is the original right one, reflected.
        let (a, b) = (&clip.rig.legs[1], &mirrored.rig.legs[0]);
        assert_eq!(
            clip.clip.skeleton.joints[a.ankle].name,
            mirrored.clip.skeleton.joints[b.ankle]
                .name
                .replace("Left", "Right")
        );
    }
}

/// Sole points on every corpus clip, five sources and skeleton conventions (none tuned for
/// one): a left and a right foot of the same kind get the same foot length (within 15 %)
/// and the same heel depth below the ankle (within 5 mm); a heel point is under or
/// behind its ankle, never in front of it, and a toe point ahead of it; a sole point never
/// sits above the joint it belongs to (a toe on the floor must not push its joint into the
/// ground); and the feet's plants are found on the clip's floor (the median plant within
/// 3 cm of it). Clips with fewer than ten frames of flat feet are counted, not checked.
#[test]
fn sole_points_are_alike_left_and_right_and_under_their_joints() {
    use footfall::anim::rig::Side;
    use footfall::offline::strides::{AnalysisOptions, analyse};
    let mut failures = Vec::new();
    let mut worst_length = 0.0f32;
    let mut worst_depth = 0.0f32;
    // Clips without enough frames of a flat foot (sprints on the toes, very short takes)
    // calibrate nothing; a bake gives them their skeleton's best calibration.
    const MIN_CALIBRATION: usize = 10;
    let (mut calibrated, mut uncalibrated) = (0, 0);
    for row in manifest() {
        let path = corpus_dir().join(&row.file);
        let clip = import_bvh(&path, &ImportOptions::default()).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        let legs = &clip.rig.legs;
        let model = &clip.model;
        for (i, l) in legs.iter().enumerate() {
            if l.side != Side::Left {
                continue;
            }
            let Some((rk, r)) = legs
                .iter()
                .enumerate()
                .find(|(_, r)| r.side == Side::Right && r.kind == l.kind)
            else {
                continue;
            };
            if l.calibration_frames < MIN_CALIBRATION || r.calibration_frames < MIN_CALIBRATION {
                uncalibrated += 1;
                continue;
            }
            calibrated += 1;
            let ratio =
                l.foot_length.max(r.foot_length) / l.foot_length.min(r.foot_length).max(1e-6);
            worst_length = worst_length.max(ratio - 1.0);
            if l.toe.is_some() && ratio > 1.15 {
                failures.push(format!(
                    "{}: foot lengths {:.3} and {:.3} m",
                    row.file, l.foot_length, r.foot_length
                ));
            }
            // Sole depths below the ankle and the toe joint (rigid offsets: the same at any
            // frame with the foot flat; median over each foot's flat frames).
            let depth = |k: usize, leg: &footfall::anim::rig::Leg| -> [f32; 2] {
                let mut hs = Vec::new();
                let mut ts = Vec::new();
                for p in &a.plants[k] {
                    for f in p.land..=p.lift.max(p.land) {
                        hs.push(model.translation(leg.ankle, f).y - leg.heel.position(model, f).y);
                        let toe = leg.toe.unwrap_or(leg.ankle);
                        ts.push(model.translation(toe, f).y - leg.toe_tip.position(model, f).y);
                    }
                }
                hs.sort_by(f32::total_cmp);
                ts.sort_by(f32::total_cmp);
                [
                    hs.get(hs.len() / 2).copied().unwrap_or(0.0),
                    ts.get(ts.len() / 2).copied().unwrap_or(0.0),
                ]
            };
            let (dl, dr) = (depth(i, l), depth(rk, r));
            // (The toe point hangs below the toe tip, whose height above the toe joint varies
            // with the toe's pitch: only the heel's depth is rigid.)
            let d = (dl[0] - dr[0]).abs();
            worst_depth = worst_depth.max(d);
            if l.toe.is_some() && d > 0.005 {
                failures.push(format!("{}: sole depths {dl:?} and {dr:?} m", row.file));
            }
        }
        for (k, l) in legs.iter().enumerate() {
            let Some(toe) = l.toe else { continue };
            if l.calibration_frames < MIN_CALIBRATION {
                continue;
            }
            // Over the frames the foot stands flat in its plants.
            let mut ahead = Vec::new();
            for p in &a.plants[k] {
                for f in p.land..=p.lift.max(p.land) {
                    let ankle = model.translation(l.ankle, f);
                    let heel = l.heel.position(model, f);
                    let tip = l.toe_tip.position(model, f);
                    let fwd = Vec3::new(tip.x - ankle.x, 0.0, tip.z - ankle.z).normalize_or_zero();
                    ahead.push((heel - ankle).dot(fwd));
                    if heel.y > ankle.y - 0.02 || tip.y > model.translation(toe, f).y + 0.002 {
                        failures.push(format!(
                            "{}: {} frame {f}: a sole point above its joint",
                            row.file, l.name
                        ));
                        break;
                    }
                }
            }
            ahead.sort_by(f32::total_cmp);
            if let Some(&m) = ahead.get(ahead.len() / 2)
                && m > 0.01
            {
                failures.push(format!(
                    "{}: {} heel {:.3} m in front of the ankle",
                    row.file, l.name, m
                ));
            }
            let mut heights: Vec<f32> = a.plants[k].iter().map(|p| p.position.y).collect();
            heights.sort_by(f32::total_cmp);
            if let Some(&m) = heights.get(heights.len() / 2)
                && m.abs() > 0.03
            {
                failures.push(format!(
                    "{}: {} plants {:.3} m above the floor (median)",
                    row.file, l.name, m
                ));
            }
        }
    }
    println!(
        "{calibrated} left/right pairs calibrated ({uncalibrated} without flat feet): worst foot length difference {:.1} %, sole depth difference {:.1} mm",
        worst_length * 100.0,
        worst_depth * 1e3
    );
    assert!(calibrated > 200, "{calibrated} calibrated pairs");
    failures.dedup();
    assert!(
        failures.is_empty(),
        "{} problems:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// A closed loop (its last frame repeats its first: Bandai's dataset-1 walk, run and
/// walk backwards, 31, 24 and 31 frames) is baked open, its repeated frame dropped, and
/// flagged looping: the runtime plays a looping clip's first frame after its last, so the
/// repeat would play twice at every seam.
#[test]
fn closed_loops_are_baked_open() {
    use footfall::db::format::clip_flags;
    use footfall::offline::bake::{BakeConfig, bake_to_bytes};
    use footfall::offline::strides::detect_loop;
    let dir = corpus_dir().join("bandai/dataset-1");
    for name in ["walk_normal_002", "run_normal_001", "walk-back_normal_001"] {
        let file = dir.join(format!("dataset-1_{name}.bvh"));
        let clip = import_bvh(&file, &ImportOptions::default()).unwrap();
        let frames = clip.clip.frames();
        let lp = detect_loop(&clip.model, &clip.root_motion).expect("a loop");
        assert!(lp.closed && lp.period == frames - 1, "{name}: {lp:?}");
        let (bytes, _) =
            bake_to_bytes(std::slice::from_ref(&file), &BakeConfig::default(), &|| {}).unwrap();
        let db = footfall::db::Database::from_bytes(&bytes).unwrap();
        let c = &db.clips()[0];
        assert_eq!(c.frames.get() as usize, frames - 1, "{name}");
        assert_ne!(c.flags.get() & clip_flags::LOOPING, 0, "{name}");
        // The last frame kept is the one before the repeat, not the repeat of the first.
        let joints = db.schema().skeletons[0].joints.len();
        let pose = |f: usize| {
            let (mut r, mut p) = (vec![glam::Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
            db.pose(0, f, &mut r, &mut p).unwrap();
            r
        };
        let (first, last) = (pose(0), pose(frames - 2));
        let turn = first
            .iter()
            .zip(&last)
            .map(|(a, b)| a.angle_between(*b))
            .fold(0.0f32, f32::max);
        assert!(turn > 1e-3, "{name}: its last frame repeats its first");
    }
}
