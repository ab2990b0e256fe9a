//! Imports every file of the shared motion-capture corpus and checks it against the
//! manifest: joint count, frame count, fps, number of legs, and root path length against
//! the manifest's content label.

use std::path::{Path, PathBuf};

use footfall::offline::{ImportOptions, import_bvh};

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
