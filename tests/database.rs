//! The `.ffdb` database: bad files are errors (every truncation, every changed byte), a
//! committed golden file keeps opening, bakes are deterministic, and the stored features
//! say what they claim (distance samples against the root path, poses against the clip).

use std::path::{Path, PathBuf};

use footfall::db::Database;
use footfall::db::format::{HEADER_SIZE, Header, frame_flags};
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::offline::synth::{BUNDLED_SCALE, generate, standard_set};
use footfall::offline::{ImportOptions, import_bvh};
use glam::{Quat, Vec3};
use zerocopy::{FromBytes, IntoBytes};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("footfall-db-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A tiny database: 0.5 s of the synthetic walk and 0.5 s of its start-stop, as BVH files.
fn tiny_inputs(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (name, seconds) in [("walk", 0.5f32), ("start_stop", 0.6)] {
        let mut spec = standard_set().into_iter().find(|s| s.name == name).unwrap();
        spec.duration = seconds;
        let clip = generate(&spec).unwrap().clip;
        let path = dir.join(format!("tiny_{name}.bvh"));
        footfall::offline::bvh::write_bvh_file(&clip, BUNDLED_SCALE, &path).unwrap();
        out.push(path);
    }
    out
}

/// The bake's configuration for [`tiny_inputs`]: clips this short (0.5 s) need no entry
/// lead, else no frame could be entered and the bake would refuse them.
fn tiny_config() -> BakeConfig {
    let mut c = BakeConfig::default();
    c.features.entry_lead = 0.0;
    c
}

fn tiny_db() -> Vec<u8> {
    // Baked once for every test (they ran in parallel in one folder, and one removing it
    // while another wrote its clips failed now and then).
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES
        .get_or_init(|| {
            let dir = temp_dir("tiny");
            let (bytes, _) = bake_to_bytes(&tiny_inputs(&dir), &tiny_config(), &|| {}).unwrap();
            std::fs::remove_dir_all(dir).ok();
            bytes
        })
        .clone()
}

fn biped_inputs() -> Vec<PathBuf> {
    standard_set()
        .iter()
        .filter(|s| !s.name.starts_with("dog"))
        .map(|s| repo().join(format!("data/synth/{}.bvh", s.name)))
        .collect()
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = tiny_db();
    assert!(
        bytes.len() < 64 * 1024,
        "tiny database is {} bytes",
        bytes.len()
    );
    Database::from_bytes(&bytes).unwrap().verify().unwrap();
    for len in 0..bytes.len() {
        let err = Database::from_bytes(&bytes[..len]).unwrap_err().to_string();
        assert!(err.starts_with("invalid database"), "{len}: {err}");
    }
}

#[test]
fn every_single_byte_change_is_caught_by_open_or_verify() {
    let bytes = tiny_db();
    let mut copy = bytes.clone();
    let (mut at_open, mut at_verify) = (0, 0);
    for i in 0..bytes.len() {
        for flip in [0x01u8, 0x80, 0xff] {
            copy[i] ^= flip;
            match Database::from_bytes(&copy) {
                Err(_) => at_open += 1,
                Ok(db) => {
                    assert!(db.verify().is_err(), "byte {i} ^ {flip:#x} not caught");
                    at_verify += 1;
                }
            }
            copy[i] = bytes[i];
        }
    }
    println!(
        "{} bytes × 3 changes: {at_open} caught by open, {at_verify} by verify",
        bytes.len()
    );
}

fn rewrite_header(bytes: &[u8], edit: impl Fn(&mut Header)) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let (mut h, _) = Header::read_from_prefix(&out).unwrap();
    edit(&mut h);
    h.header_checksum = 0.into();
    h.header_checksum = xxhash_rust::xxh3::xxh3_64(h.as_bytes()).into();
    out[..HEADER_SIZE].copy_from_slice(h.as_bytes());
    out
}

#[test]
fn wrong_magic_version_and_counts_have_clear_messages() {
    let bytes = tiny_db();
    let mut bad_magic = bytes.clone();
    bad_magic[0] = b'X';
    let e = Database::from_bytes(&bad_magic).unwrap_err().to_string();
    assert!(e.contains("not a footfall database"), "{e}");

    let e = Database::from_bytes(&rewrite_header(&bytes, |h| h.version = 3.into()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("format version 3") && e.contains("reads version 2"),
        "{e}"
    );

    let e = Database::from_bytes(&rewrite_header(&bytes, |h| {
        h.dims = (h.dims.get() + 1).into()
    }))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("section `features`") || e.contains("counts"),
        "{e}"
    );

    let e = Database::from_bytes(&rewrite_header(&bytes, |h| {
        h.frames = (h.frames.get() + 1).into()
    }))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("frame") || e.contains("clips do not add up"),
        "{e}"
    );

    let e = Database::from_bytes(&rewrite_header(&bytes, |h| h.clips = 9.into()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("clips"), "{e}");

    let e = Database::from_bytes(&bytes[..100]).unwrap_err().to_string();
    assert!(e.contains("shorter than the 128-byte header"), "{e}");
    let e = Database::from_bytes(&[]).unwrap_err().to_string();
    assert!(e.contains("0 bytes"), "{e}");
}

const GOLDEN: &str = "tests/golden/tiny_v2.ffdb";

/// Regenerates the golden file (run by hand with `--ignored` when the format version
/// changes, and keep the old one: later versions must open it or refuse it clearly).
#[test]
#[ignore]
fn regenerate_golden() {
    std::fs::write(repo().join(GOLDEN), tiny_db()).unwrap();
}

/// Format 1 (before the search index was baked into the file) is refused, with what to do,
/// rather than opened with an index built at load: a shipped game would pay a second-long
/// build on every start without knowing why.
#[test]
fn a_version_1_file_is_refused_with_a_message_to_re_bake() {
    let path = repo().join("tests/golden/tiny_v1.ffdb");
    let e = Database::open(&path).unwrap_err().to_string();
    assert!(
        e.contains("tiny_v1.ffdb") && e.contains("format version 1") && e.contains("re-bake"),
        "{e}"
    );
}

#[test]
fn the_golden_file_opens() {
    let db = Database::open(repo().join(GOLDEN)).unwrap();
    db.verify().unwrap();
    assert_eq!(db.clip_count(), 2);
    assert_eq!(db.frames(), 30 + 36);
    assert_eq!(db.dims(), 39);
    assert_eq!(db.legs(), 2);
    assert_eq!(db.schema().clip_names, ["tiny_start_stop", "tiny_walk"]);
    assert_eq!(db.schema().distances, [0.5, 1.0, 2.0]);
    let mut r = vec![Quat::IDENTITY; 21];
    let mut t = vec![Vec3::ZERO; 21];
    db.pose(1, 29, &mut r, &mut t).unwrap();
    assert!(t[0].y > 0.8 && t[0].y < 1.0, "hips at {:?}", t[0]);
}

#[test]
fn baking_is_deterministic_with_one_and_two_threads() {
    let inputs = biped_inputs();
    let config = BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let bake = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| bake_to_bytes(&inputs, &config, &|| {}).unwrap().0)
    };
    let one = bake(1);
    let two = bake(2);
    assert!(one == two, "1 and 2 threads bake different bytes");
    assert!(one == bake(2), "two bakes differ");
}

#[test]
fn open_maps_the_file_and_matches_from_bytes() {
    let dir = temp_dir("open");
    let out = dir.join("synth.ffdb");
    let report =
        footfall::offline::bake::bake_file(&biped_inputs(), &out, &BakeConfig::default(), &|| {})
            .unwrap();
    let mapped = Database::open(&out).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let owned = Database::from_bytes(&bytes).unwrap();
    mapped.verify().unwrap();
    assert_eq!(mapped.frames(), report.frames);
    assert_eq!(mapped.index().features(), owned.index().features());
    assert_eq!(mapped.frame_flags(), owned.frame_flags());
    assert_eq!(report.bytes, bytes.len());
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    std::fs::remove_dir_all(dir).ok();
}

/// De-normalised value of dimension `d` at `frame`.
fn raw(db: &Database, d: usize, frame: usize) -> f32 {
    let s = db.schema();
    let g = s.groups.iter().find(|g| g.start <= d && d < g.end).unwrap();
    db.feature(frame, d) * g.scale / g.folded_weight + s.mean[d]
}

#[test]
fn distance_samples_lie_where_the_root_has_travelled_that_far() {
    let (bytes, _) = bake_to_bytes(&biped_inputs(), &BakeConfig::default(), &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let s = db.schema();
    use footfall::db::format::RootColumn;
    let (x, z, yaw, dist) = (
        db.root_column(RootColumn::X),
        db.root_column(RootColumn::Z),
        db.root_column(RootColumn::Yaw),
        db.root_column(RootColumn::Distance),
    );
    let col = |name: &str| s.columns.iter().position(|c| c == name).unwrap();
    let mut checked = 0;
    let mut worst = 0.0f32;
    // A deterministic spread of frames.
    for k in 0..2000usize {
        let frame = (k * 7919) % db.frames();
        let (clip, local) = db.clip_of_frame(frame).unwrap();
        let c = &db.clips()[clip];
        let last = c.first_frame.get() as usize + c.frames.get() as usize - 1;
        for (i, &sd) in s.distances.iter().enumerate() {
            if db.frame_flags()[frame] & (1 << (frame_flags::SAMPLE_EXTRAPOLATED_SHIFT + i as u32))
                != 0
            {
                continue;
            }
            // Walk the stored root path forward to where it has travelled `sd` metres.
            let target = dist[frame] + sd;
            let mut g = frame;
            while g < last && dist[g + 1] < target {
                g += 1;
            }
            assert!(
                g < last,
                "sample {i} of frame {frame} (clip {clip}, {local}) should be flagged extrapolated"
            );
            let u = (target - dist[g]) / (dist[g + 1] - dist[g]);
            let p = Vec3::new(
                x[g] + (x[g + 1] - x[g]) * u,
                0.0,
                z[g] + (z[g + 1] - z[g]) * u,
            );
            let local_p = Quat::from_rotation_y(yaw[frame]).inverse()
                * (p - Vec3::new(x[frame], 0.0, z[frame]));
            let stored = Vec3::new(
                raw(&db, col(&format!("x@{sd}m")), frame),
                0.0,
                raw(&db, col(&format!("z@{sd}m")), frame),
            );
            let err = (stored - local_p).length();
            worst = worst.max(err);
            assert!(err < 0.01, "frame {frame} sample {sd} m: {err} m off");
            checked += 1;
        }
    }
    assert!(checked > 3000, "only {checked} samples checked");
    println!("{checked} distance samples, worst {:.3} mm", worst * 1e3);
}

#[test]
fn channels_say_when_clips_stop_and_where_transitions_may_start() {
    let (bytes, _) = bake_to_bytes(&biped_inputs(), &BakeConfig::default(), &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let s = db.schema();
    let clip = |name: &str| {
        let i = s.clip_names.iter().position(|n| n == name).unwrap();
        let c = db.clips()[i];
        (c.first_frame.get() as usize, c.frames.get() as usize)
    };
    // start_stop stops: the stop distance falls to zero, then stays zero.
    let (first, n) = clip("start_stop");
    let stop = &db.stop_distance()[first..first + n];
    let walking = (2.6 * 60.0) as usize;
    assert!(
        stop[walking].is_finite() && stop[walking] > 1.0,
        "{}",
        stop[walking]
    );
    assert!(stop[n - 1] == 0.0);
    for w in stop[walking..].windows(2) {
        assert!(w[1] <= w[0] + 1e-5);
    }
    // The plain walk never stops inside its clip.
    let (first, n) = clip("walk");
    assert!(
        db.stop_distance()[first..first + n / 2]
            .iter()
            .all(|d| d.is_infinite())
    );
    // Its last quarter second is the end zone, and no transition starts there.
    let flags = &db.frame_flags()[first..first + n];
    assert!(flags[n - 1] & frame_flags::END_ZONE != 0);
    assert!(flags[n - 1] & frame_flags::TRANSITION_ALLOWED == 0);
    assert!(flags[n - 30] & frame_flags::DISTANCE_EXTRAPOLATED != 0);
    // Transitions are allowed only where a foot is planted.
    for &f in db.frame_flags().iter().take(db.frames()) {
        if f & frame_flags::TRANSITION_ALLOWED != 0 {
            assert!(f >> frame_flags::PLANTED_SHIFT & 0xff != 0);
        }
    }
    // Tags come from clip names.
    let walk_tag = s.tags.iter().position(|t| t == "walk").unwrap();
    assert!(db.frame_tags()[first] & (1 << walk_tag) != 0);
}

/// How far clip `clip` of `db`, decoded and posed on `original`'s skeleton, puts any joint
/// of any frame from where `original` has it, metres.
fn replay_error(db: &Database, clip: usize, original: &footfall::offline::ImportedClip) -> f32 {
    let joints = original.clip.skeleton.joint_count();
    let (mut r, mut t) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    let mut local = footfall::anim::PoseColumns::identity(joints, original.clip.frames());
    for f in 0..original.clip.frames() {
        db.pose(clip, f, &mut r, &mut t).unwrap();
        for j in 0..joints {
            local.set(j, f, r[j], t[j]);
        }
    }
    let mut model = footfall::anim::PoseColumns::default();
    footfall::anim::fk::forward_kinematics(&original.clip.skeleton, &local, &mut model);
    (0..original.clip.frames())
        .flat_map(|f| (0..joints).map(move |j| (f, j)))
        .map(|(f, j)| (model.translation(j, f) - original.model.translation(j, f)).length())
        .fold(0.0f32, f32::max)
}

#[test]
fn stored_poses_replay_the_clip() {
    let path = repo().join("data/synth/turn_right_90.bvh");
    let (bytes, report) =
        bake_to_bytes(std::slice::from_ref(&path), &BakeConfig::default(), &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    assert!(report.max_pose_error < 5e-4, "{}", report.max_pose_error);
    let original = import_bvh(&path, &ImportOptions::default()).unwrap();
    let worst = replay_error(&db, 0, &original);
    assert!(worst < 5e-4, "replayed joints {worst} m off");
    let joints = original.clip.skeleton.joint_count();
    let (mut r, mut t) = (vec![Quat::IDENTITY; joints], vec![Vec3::ZERO; joints]);
    assert!(db.pose(0, original.clip.frames(), &mut r, &mut t).is_err());
    assert!(db.pose(5, 0, &mut r, &mut t).is_err());
}

#[test]
fn mirrored_clips_walk_the_mirror_path() {
    let path = repo().join("data/synth/turn_right_90.bvh");
    let config = BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(std::slice::from_ref(&path), &config, &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    assert_eq!(db.clip_count(), 2);
    let s = db.schema();
    let n = db.clips()[0].frames.get() as usize;
    let x = s.columns.iter().position(|c| c == "x@2m").unwrap();
    let left = s.columns.iter().position(|c| c == "left.x").unwrap();
    let right = s.columns.iter().position(|c| c == "right.x").unwrap();
    for f in 0..n {
        // The right turn becomes a left turn: lateral samples change sign.
        assert!(
            (raw(&db, x, f) + raw(&db, x, n + f)).abs() < 0.02,
            "frame {f}"
        );
        // The left foot of the mirror does what the right foot did, on the other side.
        assert!(
            (raw(&db, left, n + f) + raw(&db, right, f)).abs() < 0.01,
            "frame {f}"
        );
    }
    assert!(db.frame_flags()[n] & frame_flags::MIRRORED != 0);
}

#[test]
fn export_features_writes_a_numpy_matrix() {
    let dir = temp_dir("export");
    let db_path = dir.join("t.ffdb");
    std::fs::write(&db_path, tiny_db()).unwrap();
    let npy = dir.join("f.npy");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_footfall"))
        .arg("export-features")
        .arg(&db_path)
        .arg("--out")
        .arg(&npy)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&npy).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
    assert!(
        header.contains("'descr': '<f4'") && header.contains("'shape': (66, 39)"),
        "{header}"
    );
    assert_eq!((10 + hlen) % 64, 0);
    let data = &bytes[10 + hlen..];
    assert_eq!(data.len(), 66 * 39 * 4);
    let db = Database::open(&db_path).unwrap();
    for (f, d) in [(0usize, 0usize), (65, 38), (30, 20)] {
        let i = (f * 39 + d) * 4;
        let v = f32::from_le_bytes(data[i..i + 4].try_into().unwrap());
        assert_eq!(v, db.feature(f, d));
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(npy.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(meta["columns"].as_array().unwrap().len(), 39);
    assert_eq!(meta["clips"][1]["first_frame"], 36);
    // Inspect reads the database too.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_footfall"))
        .args(["inspect", "--json", "--verify"])
        .arg(&db_path)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 66);
    assert_eq!(
        v["sections"].as_array().unwrap().len(),
        footfall::db::format::SectionKind::ALL.len()
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bake_config_and_tag_sidecars() {
    let dir = temp_dir("config");
    let inputs = tiny_inputs(&dir);
    std::fs::write(inputs[0].with_extension("tags"), "Slow, careful\nstop").unwrap();
    let cfg_path = dir.join("bake.toml");
    std::fs::write(
        &cfg_path,
        "mirror = false\n[features]\ndistances = [1.0, 3.0]\ntimes = [0.5]\nentry_lead = 0.0\n[features.weights]\nfoot_velocity = 0.0\n",
    )
    .unwrap();
    let config = BakeConfig::read(&cfg_path).unwrap();
    let (bytes, report) = bake_to_bytes(&inputs, &config, &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let s = db.schema();
    assert_eq!(s.distances, [1.0, 3.0]);
    assert_eq!(report.dims, 4 * 2 + 2 + 9 * 2 + 3);
    let fv = s.group("foot_velocity").unwrap();
    assert_eq!(fv.default_multiplier, 0.0);
    assert_eq!(s.multipliers_for(&[("foot_velocity", 2.0)])[fv.start], 4.0);
    for t in ["careful", "slow", "stop", "tiny", "walk"] {
        assert!(
            s.tags.iter().any(|x| x == t),
            "{t} missing from {:?}",
            s.tags
        );
    }
    let careful = s.tags.iter().position(|t| t == "careful").unwrap();
    // The sidecar tags its own clip (the walk) and no other.
    let first_of = |name: &str| {
        let i = s.clip_names.iter().position(|n| n == name).unwrap();
        db.clips()[i].first_frame.get() as usize
    };
    assert!(db.frame_tags()[first_of("tiny_walk")] & (1 << careful) != 0);
    assert!(db.frame_tags()[first_of("tiny_start_stop")] & (1 << careful) == 0);
    // Unknown keys are refused, naming the file.
    std::fs::write(&cfg_path, "mirrror = true\n").unwrap();
    let e = BakeConfig::read(&cfg_path).unwrap_err().to_string();
    assert!(e.contains("bake.toml") && e.contains("mirrror"), "{e}");
    // A mix of bipeds and quadrupeds is refused.
    let e = bake_to_bytes(
        &[
            repo().join("data/synth/walk.bvh"),
            repo().join("data/synth/dog_trot.bvh"),
        ],
        &BakeConfig::default(),
        &|| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("one kind of character"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn embedded_bytes_open_without_a_file() {
    #[repr(C, align(64))]
    struct Aligned<T: ?Sized>(T);
    static GOLDEN_BYTES: &Aligned<[u8]> = &Aligned(*include_bytes!("golden/tiny_v2.ffdb"));
    let db = Database::from_static(&GOLDEN_BYTES.0).unwrap();
    db.verify().unwrap();
    assert_eq!(db.frames(), 66);
    // Misaligned bytes are copied into aligned storage and open the same.
    let mut shifted = vec![0u8; GOLDEN_BYTES.0.len() + 1];
    shifted[1..].copy_from_slice(&GOLDEN_BYTES.0);
    let leaked: &'static [u8] = Box::leak(shifted.into_boxed_slice());
    let copy = Database::from_static(&leaked[1..]).unwrap();
    assert_eq!(copy.index().features(), db.index().features());
}

/// A database mixing skeletons (LAFAN1 and Bandai) is refused with a clear error unless
/// asked for; the LAFAN1 obstacle clip's frames on the box are tagged `off_floor`, the
/// plain walks' are not.
#[test]
fn mixed_skeletons_are_refused_and_off_floor_frames_tagged() {
    let corpus = repo().join("../shared/corpus");
    let lafan = corpus.join("lafan1/obstacles1_subject1.bvh");
    let bandai = corpus.join("bandai/dataset-1/dataset-1_walk_normal_001.bvh");
    let inputs = [lafan.clone(), bandai];
    let e = bake_to_bytes(&inputs, &BakeConfig::default(), &|| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("different skeletons") && e.contains("allow_mixed_skeletons"),
        "{e}"
    );
    let mixed = BakeConfig {
        allow_mixed_skeletons: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(&inputs, &mixed, &|| {}).unwrap();
    assert_eq!(Database::from_bytes(&bytes).unwrap().clip_count(), 2);

    let walk = corpus.join("lafan1/walk4_subject1.bvh");
    let (bytes, _) = bake_to_bytes(&[lafan, walk], &BakeConfig::default(), &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let s = db.schema();
    let bit = 1u64 << s.tags.iter().position(|t| t == "off_floor").expect("tag");
    let share = |name: &str| {
        let i = s.clip_names.iter().position(|n| n == name).unwrap();
        let c = &db.clips()[i];
        let (a, n) = (c.first_frame.get() as usize, c.frames.get() as usize);
        db.frame_tags()[a..a + n]
            .iter()
            .filter(|&&t| t & bit != 0)
            .count() as f64
            / n as f64
    };
    let low = s.tags.iter().position(|t| t == "low_body");
    assert!(low.is_none(), "LAFAN1 walks upright: {:?}", s.tags);
    let (obstacles, walk) = (share("obstacles1_subject1"), share("walk4_subject1"));
    println!("off_floor: obstacles {obstacles:.3}, walk {walk:.3}");
    // (0.41 before swings lifting a foot over an obstacle counted, 0.45 since.)
    assert!(obstacles > 0.43, "obstacles {obstacles}");
    assert!(walk < 0.01, "walk {walk}");
}

/// Takes of one skeleton that began in different places (the MANN dog's captures differ
/// only in the root's offset, which its position channels replace) are one skeleton, with
/// one set of sole points, and each take replays from the file as it was; the mirror
/// images are another skeleton; Bandai's takes, whose every joint has position channels,
/// are one skeleton where their held bones agree, whatever their hips' offsets; a bone of
/// another length makes a skeleton of its own.
#[test]
fn takes_differing_only_where_they_began_share_one_skeleton() {
    let corpus = repo().join("../shared/corpus");
    let inputs = [
        corpus.join("mann_dog/D1_007_KAN01_001.bvh"),
        corpus.join("mann_dog/D1_047z_KAN01_005.bvh"),
    ];
    let bake = |inputs: &[PathBuf], mirror: bool| {
        let config = BakeConfig {
            mirror,
            allow_mixed_skeletons: true,
            ..Default::default()
        };
        let (bytes, _) = bake_to_bytes(inputs, &config, &|| {}).unwrap();
        Database::from_bytes(&bytes).unwrap()
    };
    let skeletons =
        |db: &Database| -> Vec<u32> { db.clips().iter().map(|c| c.skeleton.get()).collect() };
    let db = bake(&inputs, false);
    assert_eq!(
        (db.schema().skeletons.len(), skeletons(&db)),
        (1, vec![0, 0])
    );
    // The second take replays from the file where it was, not where the first began.
    let original = import_bvh(&inputs[1], &ImportOptions::default()).unwrap();
    let worst = replay_error(&db, 1, &original);
    assert!(worst < 5e-4, "the second take replays {worst} m off");
    let one = db.schema().skeletons.clone();
    let mirrored = bake(&inputs, true);
    let (two, of) = (&mirrored.schema().skeletons, skeletons(&mirrored));
    assert_eq!(two.len(), 2, "originals and mirror images");
    assert_eq!(of.iter().filter(|&&s| s == of[0]).count(), 2);
    assert_eq!(
        one[0]
            .legs
            .iter()
            .map(|l| l.toe_tip.offset)
            .collect::<Vec<_>>(),
        two[of[0] as usize]
            .legs
            .iter()
            .map(|l| l.toe_tip.offset)
            .collect::<Vec<_>>()
    );
    // Bandai: every joint has six channels; the hips' offsets of these takes are 4.5 m
    // apart (where each take began), the bones they hold agree.
    let bandai = corpus.join("bandai/dataset-1");
    let pair = [
        bandai.join("dataset-1_walk_normal_001.bvh"),
        bandai.join("dataset-1_dash_active_001.bvh"),
    ];
    let db = bake(&pair, false);
    assert_eq!(
        (db.schema().skeletons.len(), skeletons(&db)),
        (1, vec![0, 0])
    );

    // A forearm 1 cm longer in one take: two skeletons.
    let dir = std::env::temp_dir().join(format!("footfall_skel_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(&inputs[1]).unwrap();
    let at = text.find("JOINT RightForeArm").unwrap();
    let offset = at + text[at..].find("OFFSET").unwrap();
    let end = offset + text[offset..].find('\n').unwrap();
    let numbers: Vec<f32> = text[offset + 6..end]
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let longer = format!("OFFSET {} {} {}", numbers[0] + 1.0, numbers[1], numbers[2]);
    let changed = dir.join("longer_forearm.bvh");
    std::fs::write(
        &changed,
        format!("{}{}{}", &text[..offset], longer, &text[end..]),
    )
    .unwrap();
    let apart = bake(&[inputs[0].clone(), changed], false);
    assert_eq!(
        (apart.schema().skeletons.len(), skeletons(&apart)),
        (2, vec![0, 1])
    );
    // A shin 1 cm longer where position channels set it (every frame's value, not the
    // offset): two skeletons too, although the channels replace every offset.
    let text = std::fs::read_to_string(&pair[0]).unwrap();
    let motion = text.find("Frame Time").unwrap();
    let motion = motion + text[motion..].find('\n').unwrap() + 1;
    let shin = 19 * 6; // LowerLeg_R's Xposition: the 20th joint, six channels each
    let mut longer = text[..motion].to_string();
    for line in text[motion..].lines().filter(|l| !l.trim().is_empty()) {
        let mut values: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        values[shin] -= 1.0;
        let row: Vec<String> = values.iter().map(|v| v.to_string()).collect();
        longer.push_str(&row.join(" "));
        longer.push('\n');
    }
    let changed = dir.join("longer_shin.bvh");
    std::fs::write(&changed, longer).unwrap();
    let apart = bake(&[pair[0].clone(), changed], false);
    assert_eq!(
        (apart.schema().skeletons.len(), skeletons(&apart)),
        (2, vec![0, 1])
    );
    std::fs::remove_dir_all(dir).ok();
}

/// No ordinary walk, run or sprint is `off_floor` (the high-step rule must not take a
/// running foot kicked up behind the body, or a sprint's knee drive, for one stepping over
/// an obstacle), on four sources: Bandai, GAMES-105, CMU and LAFAN1.
#[test]
fn ordinary_gaits_are_on_the_floor() {
    let corpus = repo().join("../shared/corpus");
    let mut inputs: Vec<PathBuf> = ["dash", "run", "walk"]
        .iter()
        .flat_map(|g| {
            ["normal_001", "active_001", "giant_001"]
                .map(|s| corpus.join(format!("bandai/dataset-1/dataset-1_{g}_{s}.bvh")))
        })
        .collect();
    inputs.extend(
        [
            "games105/run_forward.bvh",
            "games105/walk60.bvh",
            "cmu/02_01.bvh",
            "lafan1/walk4_subject1.bvh",
        ]
        .map(|f| corpus.join(f)),
    );
    let config = BakeConfig {
        allow_mixed_skeletons: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(&inputs, &config, &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let Some(tag) = db.schema().tags.iter().position(|t| t == "off_floor") else {
        return; // no frame has it: nothing to check
    };
    for c in db.clips() {
        let (a, n) = (c.first_frame.get() as usize, c.frames.get() as usize);
        let off = db.frame_tags()[a..a + n]
            .iter()
            .filter(|&&t| t >> tag & 1 != 0)
            .count();
        assert_eq!(
            off,
            0,
            "{}: {off} of {n} frames off_floor",
            db.schema().clip_names[c.name.get() as usize]
        );
    }
}

/// The MANN dog's `low_body` frames (hips below 0.6 leg lengths: sitting, lying) are the ones
/// where it rests: some frames have it, hardly any frame moving faster than a walk does.
#[test]
fn a_resting_dog_is_low_body_and_a_moving_one_is_not() {
    let dog = repo().join("../shared/corpus/mann_dog");
    let (bytes, _) = bake_to_bytes(&[dog], &BakeConfig::default(), &|| {}).unwrap();
    let db = Database::from_bytes(&bytes).unwrap();
    let bit = 1u64
        << db
            .schema()
            .tags
            .iter()
            .position(|t| t == "low_body")
            .expect("tag");
    let frames = db.frames();
    let low: Vec<usize> = (0..frames)
        .filter(|&f| db.frame_tags()[f] & bit != 0)
        .collect();
    let moving = (0..frames).filter(|&f| db.speed()[f] > 0.5).count();
    let low_moving = low.iter().filter(|&&f| db.speed()[f] > 0.5).count();
    println!(
        "low_body: {} of {frames} frames; {low_moving} of the {moving} moving faster than 0.5 m/s",
        low.len()
    );
    assert!(low.len() * 100 > frames, "{} low_body frames", low.len());
    assert!(
        low_moving * 100 < moving,
        "{low_moving} of {moving} moving frames"
    );
}

/// A bake no search could ever enter (every clip shorter than its end zone and entry
/// lead: `end_zone = 1e9` used to bake such a file silently) is refused, saying why.
#[test]
fn a_database_without_an_enterable_frame_is_refused() {
    let dir = temp_dir("no-entry");
    let e = match bake_to_bytes(&tiny_inputs(&dir), &BakeConfig::default(), &|| {}) {
        Ok(_) => panic!("baked"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("may be entered by a search") && e.contains("entry_lead"),
        "{e}"
    );
    std::fs::remove_dir_all(dir).ok();
}
