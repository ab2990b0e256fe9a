//! Regression tests for bad `.ffdb` input found while fuzzing `Database` (see
//! `fuzz/fuzz_targets/open_db.rs`): each test names what used to go wrong.

use std::path::PathBuf;

use footfall::db::format::{ClipRecord, Counts, SectionKind};
use footfall::db::schema::SkeletonInfo;
use footfall::db::{Database, Schema};
use zerocopy::FromBytes;

fn golden() -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/tiny_v2.ffdb");
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The counts and every section (kind, bytes) of a database file, in file order.
fn split(bytes: &[u8]) -> (Counts, Vec<(SectionKind, Vec<u8>)>) {
    let db = Database::from_bytes(bytes).unwrap();
    let sections = db
        .sections()
        .into_iter()
        .map(|(k, b)| (k, b.to_vec()))
        .collect();
    (db.counts(), sections)
}

/// The file of these counts and sections, with valid offsets, lengths and checksums (the
/// library's own assembler, as the bake writes files).
fn assemble(counts: Counts, sections: &[(SectionKind, Vec<u8>)]) -> Vec<u8> {
    let refs: Vec<(SectionKind, &[u8])> = sections.iter().map(|(k, b)| (*k, &b[..])).collect();
    footfall::db::write::assemble(counts, &refs)
}

#[test]
fn the_test_assembler_rebuilds_a_valid_file() {
    let bytes = golden();
    let (counts, sections) = split(&bytes);
    let again = assemble(counts, &sections);
    assert!(again == bytes, "split + assemble changed the golden file");
    Database::from_bytes(&again).unwrap().verify().unwrap();
}

/// `open` used to wrap the validation error, itself an `Error::Database`, in another one:
/// "invalid database: x.ffdb: invalid database: file is 200 bytes but ...".
#[test]
fn open_says_invalid_database_once_and_names_the_file() {
    let path = std::env::temp_dir().join(format!("footfall-dbreg-{}.ffdb", std::process::id()));
    let length = golden().len();
    std::fs::write(&path, &golden()[..200]).unwrap();
    let err = Database::open(&path).unwrap_err().to_string();
    std::fs::remove_file(&path).ok();
    assert_eq!(
        err,
        format!(
            "invalid database: {}: file is 200 bytes but its header says {length} (truncated or padded)",
            path.display()
        )
    );
}

/// The expected size of each column section is a product of header counts. On 32-bit
/// targets those products overflow for frame counts open accepts (up to 2³¹): `Features`
/// (checked) then skipped its size check altogether, and the others (unchecked) wrapped to
/// 0 for 2³⁰ frames. This file, with 2³⁰ frames, 8 dimensions, empty column sections and
/// a joint-less skeleton (so no pose bytes are needed), consistent otherwise and with every
/// checksum right, then opened, and the first column view panicked. It must be refused, on
/// every target.
#[test]
fn section_sizes_whose_counts_overflow_are_refused() {
    let frames: u64 = 1 << 30;
    let dims: u32 = 8;
    let (mut counts, mut sections) = split(&golden());
    counts.frames = frames as usize;
    counts.padded = frames as usize;
    counts.dims = dims as usize;
    for (kind, data) in &mut sections {
        match kind {
            SectionKind::Schema => {
                let mut s: Schema = serde_json::from_slice(data).unwrap();
                s.columns = (0..dims).map(|d| format!("d{d}")).collect();
                s.mean = vec![0.0; dims as usize];
                s.groups.truncate(1);
                s.groups[0].start = 0;
                s.groups[0].end = dims as usize;
                s.skeletons.push(SkeletonInfo {
                    joints: Vec::new(),
                    legs: Vec::new(),
                });
                *data = serde_json::to_vec(&s).unwrap();
            }
            SectionKind::Clips => {
                let clips = <[ClipRecord]>::mut_from_bytes(data).unwrap();
                let last = clips.len() - 1;
                for (i, c) in clips.iter_mut().enumerate() {
                    c.skeleton = 1.into();
                    c.frames = (if i == last {
                        frames as u32 - last as u32
                    } else {
                        1
                    })
                    .into();
                    c.first_frame = (i as u32).into();
                }
            }
            SectionKind::Poses | SectionKind::Strides => {}
            _ => data.clear(),
        }
    }
    let bytes = assemble(counts, &sections);
    let err = Database::from_bytes(&bytes)
        .map(|db| db.feature(0, 0))
        .unwrap_err()
        .to_string();
    assert!(err.contains("section `features`"), "{err}");
}

/// A file written wrong (valid checksums, damaged contents) is refused when the runtime
/// opens it for locomotion, with what is wrong, instead of an index out of bounds in the
/// first frame: a stride index past the stride table, a joint whose parent comes after it,
/// a non-finite root-motion value, a non-finite joint translation.
#[test]
fn locomotion_refuses_a_database_written_wrong() {
    use footfall::runtime::locomotion::LocomotionData;
    let bytes = golden();
    let db = std::sync::Arc::new(Database::from_bytes(&bytes).unwrap());
    let (legs, padded) = (db.legs(), db.padded_frames());
    assert!(LocomotionData::new(db.clone()).is_ok());
    let damaged = |kind: SectionKind, change: &dyn Fn(&mut Vec<u8>)| -> String {
        let (counts, mut sections) = split(&bytes);
        for (k, data) in &mut sections {
            if *k == kind {
                change(data);
            }
        }
        let file = assemble(counts, &sections);
        let db = Database::from_bytes(&file).expect("the damage passes the checksums");
        match LocomotionData::new(db) {
            Ok(_) => panic!("{kind:?}: accepted"),
            Err(e) => e.to_string(),
        }
    };
    // Trajectories: progression, offset x y z, rotation offset, stride, flags per leg.
    let stride_at = ((5 * legs) * padded + 3) * 4;
    let e = damaged(SectionKind::Trajectories, &|d| {
        d[stride_at..stride_at + 4].copy_from_slice(&262_144u32.to_le_bytes())
    });
    assert!(
        e.contains("damaged database") && e.contains("stride index"),
        "{e}"
    );
    let e = damaged(SectionKind::Root, &|d| {
        d[8..12].copy_from_slice(&f32::NAN.to_le_bytes())
    });
    assert!(e.contains("root motion"), "{e}");
    let e = damaged(SectionKind::Schema, &|d| {
        let mut schema: Schema = serde_json::from_slice(d).unwrap();
        schema.skeletons[0].joints[1].parent = Some(40);
        *d = serde_json::to_vec(&schema).unwrap();
    });
    assert!(e.contains("parent"), "{e}");
    // The translations LocomotionData::new checks are the ones a pose decodes.
    let clip0 = db.clips()[0];
    let sk = &db.schema().skeletons[clip0.skeleton.get() as usize];
    let translated: Vec<usize> = sk.translated_joints().collect();
    let mut from_poses = Vec::new();
    let (mut r, mut t) = (
        vec![glam::Quat::IDENTITY; sk.joints.len()],
        vec![glam::Vec3::ZERO; sk.joints.len()],
    );
    for f in 0..clip0.frames.get() as usize {
        db.pose(0, f, &mut r, &mut t).unwrap();
        from_poses.extend(translated.iter().map(|&j| t[j]));
    }
    assert!(!from_poses.is_empty());
    assert_eq!(
        db.animated_translations(0).unwrap().collect::<Vec<_>>(),
        from_poses
    );
    // A NaN (or absurd) animated translation in the poses: every joint of the clip went
    // NaN, and with them the feet (found by the locomotion_db fuzz target).
    let at =
        clip0.pose_offset.get() as usize + clip0.frames.get() as usize * sk.joints.len() * 8 + 4;
    for bad in [f32::NAN, 5e21] {
        let e = damaged(SectionKind::Poses, &|d| {
            d[at..at + 4].copy_from_slice(&bad.to_le_bytes())
        });
        assert!(e.contains("translation"), "{e}");
    }
    // Finite but absurd values: a trajectory offset of 1e22 m or a footstep yaw of 1e25
    // turned into NaN feet a few operations later (the locomotion_db fuzz target).
    let offset_at = ((legs + 1) * padded + 2) * 4; // column 1 (offset x), leg 1, frame 2
    let e = damaged(SectionKind::Trajectories, &|d| {
        d[offset_at..offset_at + 4].copy_from_slice(&(-4.9e22f32).to_le_bytes())
    });
    assert!(e.contains("trajectory column OffsetX"), "{e}");
    let e = damaged(SectionKind::Strides, &|d| {
        // Stride 0's previous footstep yaw (after foot, flags, start, end, prev x y z).
        d[28..32].copy_from_slice(&(-5.6e25f32).to_le_bytes())
    });
    assert!(e.contains("stride 0"), "{e}");
}
