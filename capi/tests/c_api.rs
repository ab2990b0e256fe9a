//! The C ABI from C: `tests/c/crowd.c`, compiled with the system's C compiler against the
//! static library, runs a crowd and writes what it read; the same run through the Rust API
//! must give the same bytes. The header also compiles as C++: docs/embedding.md's snippet,
//! which is `tests/c/snippet.cpp`, is built and run.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::runtime::ground::{Ground, Hit};
use footfall::runtime::locomotion::{Crowd, Facing, Goal, LocomotionData, Settings};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::{Quat, Vec3};

const CHARACTERS: usize = 4;
const FRAMES: usize = 300;
const BLOCKS_PER_FRAME: u64 = 4000;

fn capi_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn work_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("capi");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The bundled biped clips, baked (mirrored) into a file, once per run.
fn database() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| bake_file(&work_dir()))
}

fn bake_file(dir: &Path) -> PathBuf {
    let synth = capi_dir().join("../data/synth");
    let inputs: Vec<PathBuf> = ["walk", "run", "turn_right_90", "start_stop", "walk_slow"]
        .iter()
        .map(|n| synth.join(format!("{n}.bvh")))
        .collect();
    let config = BakeConfig {
        mirror: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(&inputs, &config, &|| {}).expect("bake");
    let path = dir.join("bipeds.ffdb");
    std::fs::write(&path, bytes).expect("write the database");
    path
}

/// The static library cargo built with this test, beside it in `target/<profile>/deps/`
/// (`cargo test` builds the library's every crate type there; only `cargo build` copies them
/// up to `target/<profile>/`, so that copy may be stale).
fn static_library() -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    let lib = exe.with_file_name("libfootfall_capi.a");
    assert!(
        lib.exists(),
        "{} is missing (cargo builds it with the tests)",
        lib.display()
    );
    lib
}

/// The C program's ground, in Rust: a ramp rising 5 cm per metre along +X.
struct Ramp;

impl Ground for Ramp {
    fn raycast_down(&self, x: f32, _z: f32, from: f32) -> Option<Hit> {
        let height = 0.05 * x;
        (height <= from).then(|| Hit {
            height,
            // As the C ABI normalises what a callback returns.
            normal: Vec3::new(-0.05, 1.0, 0.0).normalize_or_zero(),
        })
    }
}

/// What `crowd.c` writes, made through the Rust API.
fn rust_run(db: &Path) -> Vec<u8> {
    let db = Database::open(db).unwrap();
    db.verify().unwrap();
    let data = Arc::new(LocomotionData::new(db).unwrap());
    let settings: Settings = serde_json::from_str("{\"search_interval\": 0.25}").unwrap();
    let mut crowd = Crowd::new(data.clone(), settings, 1, CHARACTERS).unwrap();
    let mut ids = Vec::new();
    for i in 0..CHARACTERS {
        let x = 2.0 * i as f32;
        let points = [
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x + 1.5, 0.0, 4.0),
            Vec3::new(x - 1.0, 0.0, 7.0),
        ];
        let path = if i % 2 == 1 {
            Route::spline(&points, 0.1).unwrap()
        } else {
            Route::polyline(&points).unwrap()
        };
        let facing = if i == 3 {
            Facing::Target(Vec3::new(10.0, 0.0, 4.0))
        } else {
            Facing::Path
        };
        ids.push(
            crowd
                .spawn(Goal {
                    path,
                    facing,
                    speed: 1.0 + 0.2 * i as f32,
                    stop_at_end: true,
                })
                .unwrap(),
        );
    }
    let mut out = Vec::new();
    let max = data.max_joints();
    let (mut rot, mut pos) = (vec![Quat::IDENTITY; max], vec![Vec3::ZERO; max]);
    for _ in 0..FRAMES {
        crowd.update(1.0 / 60.0, &Ramp, Budget::Blocks(BLOCKS_PER_FRAME));
        for &id in &ids {
            floats(&mut out, &crowd.position(id).unwrap().to_array());
            floats(&mut out, &[crowd.yaw(id).unwrap()]);
            out.extend_from_slice(&crowd.frame(id).unwrap().to_le_bytes());
            let n = crowd.local_pose(id, &mut rot, &mut pos).unwrap();
            for q in &rot[..n] {
                floats(&mut out, &q.to_array());
            }
            for p in &pos[..n] {
                floats(&mut out, &p.to_array());
            }
            for f in crowd.feet(id).unwrap() {
                floats(&mut out, &f.footbase.position.to_array());
                floats(&mut out, &f.soles[0].to_array());
                floats(&mut out, &f.soles[1].to_array());
                out.push(f.planted as u8);
            }
        }
        for e in crowd.events() {
            out.extend_from_slice(&e.character.0.to_le_bytes());
            out.extend_from_slice(&u32::from(e.foot).to_le_bytes());
            floats(&mut out, &e.landed.to_array());
        }
    }
    out
}

fn floats(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn compile(cc: &str, args: &[&str], sources: &[&Path], out: &Path, lib: Option<&Path>) {
    let mut cmd = Command::new(cc);
    cmd.args(args)
        .arg("-I")
        .arg(capi_dir().join("include"))
        .args(sources)
        .arg("-o")
        .arg(out);
    if let Some(lib) = lib {
        cmd.arg(lib)
            .args(["-lpthread", "-ldl", "-lm", "-lrt", "-lutil", "-lgcc_s"]);
    }
    let status = cmd
        .status()
        .unwrap_or_else(|e| panic!("{cc} could not run ({e}): the C test needs a C compiler"));
    assert!(status.success(), "{cc} failed on {sources:?}");
}

#[test]
fn a_c_program_runs_a_crowd_and_reads_the_same_bytes_as_rust() {
    let (dir, db) = (work_dir(), database());
    let exe = dir.join("crowd");
    compile(
        "cc",
        &["-std=c11", "-Wall", "-Wextra", "-Werror", "-O2"],
        &[&capi_dir().join("tests/c/crowd.c")],
        &exe,
        Some(&static_library()),
    );
    let written = dir.join("c_output.bin");
    let run = Command::new(&exe)
        .arg(db)
        .arg(&written)
        .output()
        .expect("run the C program");
    let stdout = String::from_utf8_lossy(&run.stdout);
    println!("{stdout}");
    assert!(
        run.status.success(),
        "the C program failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let c = std::fs::read(&written).unwrap();
    let rust = rust_run(db);
    assert!(c.len() > 100_000, "{} bytes", c.len());
    assert_eq!(
        c.len(),
        rust.len(),
        "the C and Rust runs wrote different lengths"
    );
    let first = c.iter().zip(&rust).position(|(a, b)| a != b);
    assert!(first.is_none(), "the runs differ from byte {first:?}");
}

#[test]
fn the_documented_cpp_snippet_compiles_and_walks_a_character_to_its_goal() {
    let snippet = capi_dir().join("tests/c/snippet.cpp");
    let text = std::fs::read_to_string(&snippet).unwrap();
    let readme = std::fs::read_to_string(capi_dir().join("../docs/embedding.md")).unwrap();
    assert!(
        readme.contains(text.trim_end()),
        "docs/embedding.md's C++ snippet is not tests/c/snippet.cpp"
    );
    let exe = work_dir().join("snippet");
    compile(
        "c++",
        &[
            "-std=c++17",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ],
        &[&snippet],
        &exe,
        Some(&static_library()),
    );
    let run = Command::new(&exe).arg(database()).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success() && stdout.starts_with("arrived 1"),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
}
