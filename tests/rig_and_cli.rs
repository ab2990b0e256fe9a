//! Rig files, leg-detection errors, and the `footfall inspect` and `footfall simulate` commands.

use std::path::{Path, PathBuf};
use std::process::Command;

use footfall::offline::{ImportOptions, import::import_bvh_str, import_bvh};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("footfall-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A two-legged skeleton whose joint names say nothing about legs.
const ANONYMOUS: &str = "HIERARCHY
ROOT a
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT b
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT c
    {
      OFFSET 0 -44 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT d
      {
        OFFSET 0 -43 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -8 15
        }
      }
    }
  }
  JOINT e
  {
    OFFSET -10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT f
    {
      OFFSET 0 -44 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT g
      {
        OFFSET 0 -43 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -8 15
        }
      }
    }
  }
  JOINT h
  {
    OFFSET 0 60 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 100 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
0 100 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
";

#[test]
fn unknown_skeleton_says_which_rig_file_to_write() {
    let err = import_bvh_str(ANONYMOUS, "robot.bvh", &ImportOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("no legs found"), "{msg}");
    assert!(msg.contains("robot.rig.toml"), "{msg}");
    assert!(msg.contains("--rig"), "{msg}");
}

#[test]
fn a_rig_file_beside_the_clip_overrides_detection() {
    let dir = temp_dir("rigfile");
    let clip = dir.join("robot.bvh");
    std::fs::write(&clip, ANONYMOUS).unwrap();
    std::fs::write(
        dir.join("robot.rig.toml"),
        r#"
[[leg]]
name = "left"
chain = ["b", "c", "d"]

[[leg]]
name = "right"
chain = ["e", "f", "g"]
toe = { joint = "g", offset = [0.0, -0.08, 0.15] }
"#,
    )
    .unwrap();
    let imported = import_bvh(&clip, &ImportOptions::default()).unwrap();
    assert_eq!(imported.rig.legs.len(), 2);
    assert_eq!(imported.rig.legs[0].name, "left");
    assert_eq!(
        imported.rig.legs[1].toe_tip.offset,
        glam::Vec3::new(0.0, -0.08, 0.15)
    );
    assert_eq!(
        imported.rig_file.as_deref(),
        Some(dir.join("robot.rig.toml").as_path())
    );

    // JSON works too, passed explicitly; a wrong joint name is a clear error.
    let json = dir.join("other.json");
    std::fs::write(
        &json,
        r#"{"leg": [{"name": "left", "chain": ["b", "c", "nope"]}]}"#,
    )
    .unwrap();
    let err = import_bvh(
        &clip,
        &ImportOptions {
            rig_file: Some(json),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("`nope`"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

fn footfall(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_footfall"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

#[test]
fn inspect_json_reports_the_clip() {
    let out = footfall(&["inspect", "data/synth/walk.bvh", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["joints"], 21);
    assert_eq!(v["frames"], 360);
    assert!((v["fps"].as_f64().unwrap() - 60.0).abs() < 1e-6);
    assert!((v["scale_to_metres"].as_f64().unwrap() - 0.01).abs() < 1e-9);
    let legs = v["legs"].as_array().unwrap();
    assert_eq!(legs.len(), 2);
    assert_eq!(legs[0]["name"], "left");
    assert_eq!(legs[0]["chain"][0], "LeftUpLeg");
    assert_eq!(legs[0]["foot"], "LeftFoot");
    assert_eq!(legs[0]["toe"], "LeftToe");
    let path = v["root_path_m"].as_f64().unwrap();
    assert!((path - 7.8).abs() < 0.2, "{path}");
}

#[test]
fn inspect_fails_with_the_parse_error() {
    let dir = temp_dir("badbvh");
    let bad = dir.join("bad.bvh");
    std::fs::write(&bad, ANONYMOUS.replace("Frames: 2", "Frames: 3")).unwrap();
    let out = footfall(&["inspect", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.bvh:"), "{err}");
    assert!(err.contains("truncated motion"), "{err}");
    std::fs::remove_dir_all(dir).ok();
    assert!(!Path::new("bad.bvh").exists());
}

#[test]
fn simulate_writes_the_documented_outputs() {
    let dir = temp_dir("simulate");
    let db = dir.join("walk.ffdb");
    let out = footfall(&[
        "bake",
        "-o",
        db.to_str().unwrap(),
        "data/synth/walk.bvh",
        "data/synth/walk_slow.bvh",
        "data/synth/start_stop.bvh",
        "data/synth/turn_right_90.bvh",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = dir.join("run");
    let html = dir.join("viewer.html");
    let out = footfall(&[
        "simulate",
        db.to_str().unwrap(),
        "--scenario",
        "data/scenarios/straight.json",
        "--out-dir",
        run.to_str().unwrap(),
        "--joints",
        "--html",
        html.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let header = |f: &str| {
        let text = std::fs::read_to_string(run.join(f)).unwrap();
        let mut lines = text.lines();
        let h = lines.next().unwrap().to_string();
        (h, lines.count())
    };
    let frames = 720; // 12 s at 60 Hz, one character
    assert_eq!(
        header("root.csv"),
        (
            "frame,time,character,x,y,z,yaw,clip,clip_frame".into(),
            frames
        )
    );
    assert_eq!(
        header("feet.csv"),
        (
            "frame,time,character,foot,x,y,z,yaw,planted,heel_x,heel_y,heel_z,toe_x,toe_y,toe_z"
                .into(),
            2 * frames
        )
    );
    let (h, steps) = header("footsteps.csv");
    assert_eq!(
        h,
        "character,foot,frame,x,y,z,predicted_x,predicted_y,predicted_z,posed_x,posed_y,posed_z"
    );
    assert!(steps > 8, "{steps} footsteps");
    let (h, rows) = header("joints.csv");
    assert_eq!(h, "frame,time,character,joint,x,y,z");
    assert_eq!(rows % frames, 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    for key in [
        "skate_weighted_mm_per_frame",
        "contact_p99_m",
        "slide_mean_mm",
        "penetration",
        "bone_error_max_m",
        "pops_per_second",
        "transitions_per_second",
        "landing_height_p99_m",
        "landing_reach_p95_m",
        "prediction_mean_m",
        "path_rms_m",
        "stop_root_max_m",
        "trajectory_error_m",
        "characters",
    ] {
        assert!(!summary[key].is_null(), "summary.json has {key}");
    }
    assert_eq!(summary["mode"], "retargeted");
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(
        page.contains("\"runs\":[") && !page.contains("http"),
        "self-contained viewer"
    );
    // A bad scenario: a clear error naming the file, nothing written.
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"dt": 0, "duration": 1, "ground": {"flat": {}}, "characters": []}"#,
    )
    .unwrap();
    let out = footfall(&[
        "simulate",
        db.to_str().unwrap(),
        "--scenario",
        bad.to_str().unwrap(),
        "--out-dir",
        dir.join("never").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("dt"), "{err}");
    assert!(!dir.join("never").exists());
    std::fs::remove_dir_all(dir).ok();
}

/// Bad input on the command line is a clear error, never a panic: a clip without frames
/// has no strides and is not baked; a thread count of 0 or 100 000 and settings whose
/// limits cross are refused before anything runs.
#[test]
fn bad_input_is_an_error_not_a_panic() {
    let dir = temp_dir("bad-input");
    let walk = std::fs::read_to_string(repo().join("data/synth/walk.bvh")).unwrap();
    let zero = dir.join("zero.bvh");
    std::fs::write(
        &zero,
        format!(
            "{}MOTION\nFrames: 0\nFrame Time: 0.0166667\n",
            &walk[..walk.find("MOTION").unwrap()]
        ),
    )
    .unwrap();
    let zero = zero.to_str().unwrap();
    let out = footfall(&["strides", zero]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("0 plants,   0 strides"), "{text}");
    let db = dir.join("zero.ffdb");
    let out = footfall(&["bake", "--out", db.to_str().unwrap(), zero]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no motion frames"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!db.exists());
    // Threads and settings (on the bundled demo database the main job bakes).
    let demo = repo().join("target/footfall-demo/synth-biped.ffdb");
    if !demo.exists() {
        assert!(footfall(&["demo"]).status.success());
    }
    let demo = demo.to_str().unwrap();
    let out_dir = dir.join("out");
    let sim = |extra: &[&str]| {
        let mut args = vec![
            "simulate",
            demo,
            "--scenario",
            "data/scenarios/straight.json",
            "--out-dir",
            out_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        footfall(&args)
    };
    for threads in ["0", "100000"] {
        let out = sim(&["--threads", threads]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("--threads"),
            "{threads}: {err}"
        );
    }
    for (settings, field) in [
        (r#"{"max_speed_scale": 0.3}"#, "max_speed_scale"),
        (r#"{"min_speed_scale": -1}"#, "min_speed_scale"),
        (r#"{"min_stop_scale": 0}"#, "min_stop_scale"),
        (r#"{"blend_halflife": -0.1}"#, "blend_halflife"),
        (
            r#"{"prediction_follow_speed": -1}"#,
            "prediction_follow_speed",
        ),
    ] {
        let file = dir.join("settings.json");
        std::fs::write(&file, settings).unwrap();
        let out = sim(&["--settings", file.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(field),
            "{settings}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // A settings file's mode and samples hold unless a flag asks otherwise (they were
    // silently replaced by the flags' defaults).
    let file = dir.join("settings.json");
    std::fs::write(&file, r#"{"mode": "baseline", "samples": "time"}"#).unwrap();
    let summary = |extra: &[&str]| {
        let mut args = vec!["--settings", file.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = sim(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
        (
            s["mode"].as_str().unwrap().to_string(),
            s["samples"].as_str().unwrap().to_string(),
        )
    };
    assert_eq!(summary(&[]), ("baseline".into(), "time".into()));
    std::fs::write(&file, r#"{"min_dwell": 0.5}"#).unwrap();
    assert_eq!(summary(&[]), ("retargeted".into(), "distance".into()));
    assert_eq!(
        summary(&["--baseline", "--time-samples"]),
        ("baseline".into(), "time".into())
    );
    // A damaged database is caught before a run: simulate and search verify checksums.
    let mut bytes = std::fs::read(demo).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    let damaged = dir.join("damaged.ffdb");
    std::fs::write(&damaged, &bytes).unwrap();
    let out = footfall(&[
        "simulate",
        damaged.to_str().unwrap(),
        "--scenario",
        "data/scenarios/straight.json",
        "--out-dir",
        out_dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("checksum"), "{err}");
    // Outputs never replace an input or anything but a regular file.
    let walk = repo().join("data/synth/walk.bvh");
    let copy = dir.join("walk.bvh");
    std::fs::copy(&walk, &copy).unwrap();
    let c = copy.to_str().unwrap();
    for args in [
        vec!["strides", c, "--csv", c],
        vec!["bake", "--out", c, c],
        vec!["bake", "--out", "/dev/null", c],
    ] {
        let out = footfall(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success()
                && (err.contains("is an input") || err.contains("not a regular file")),
            "{args:?}: {err}"
        );
    }
    assert_eq!(std::fs::read(&copy).unwrap(), std::fs::read(&walk).unwrap());
    // Search queries: a row that is not finite, and a shape whose size overflows.
    let npy = |shape: &str, values: &[f32]| -> Vec<u8> {
        let mut header =
            format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({shape}), }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        for v in values {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    };
    let dims = 39;
    let mut row = vec![0.0f32; dims];
    row[7] = f32::NAN;
    let q = dir.join("q.npy");
    let results = dir.join("r.csv");
    for (bytes, says) in [
        (npy(&format!("1, {dims}"), &row), "query 0 column 7"),
        (npy("4611686018427387904, 39", &[]), "values"),
    ] {
        std::fs::write(&q, bytes).unwrap();
        let out = footfall(&[
            "search",
            demo,
            "--queries",
            q.to_str().unwrap(),
            "--out",
            results.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{says}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!results.exists());
    // A `.ffdb` whose first bytes are damaged is inspected as a database and said to be
    // one, not parsed as BVH.
    let garbage = dir.join("garbage.ffdb");
    std::fs::write(&garbage, b"garbage").unwrap();
    let out = footfall(&["inspect", garbage.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("invalid database"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn every_command_that_prints_results_can_print_json_with_the_same_flags() {
    let dir = temp_dir("json");
    let json = |args: &[&str]| -> serde_json::Value {
        let out = footfall(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
            panic!(
                "{args:?}: not JSON ({e}): {}",
                String::from_utf8_lossy(&out.stdout)
            )
        })
    };
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (db, npy, csv) = (dir.join("w.ffdb"), dir.join("f.npy"), dir.join("r.csv"));
    // The import flags are the same on bake as on inspect and strides.
    let baked = json(&[
        "bake",
        "data/synth/walk.bvh",
        "-o",
        &s(&db),
        "--scale",
        "1",
        "--json",
    ]);
    assert_eq!(baked["clips"], 1);
    assert!(baked["frames"].as_u64().unwrap() > 100);
    let exported = json(&["export-features", &s(&db), "-o", &s(&npy), "--json"]);
    assert_eq!(exported["frames"], baked["frames"]);
    let searched = json(&[
        "search",
        &s(&db),
        "--queries",
        &s(&npy),
        "-o",
        &s(&csv),
        "--json",
    ]);
    assert_eq!(searched["queries"], baked["frames"]);
    // (The walk baked at its own scale: at 1 m per unit the character is a giant who
    // reaches the end of the path in a second and stands.)
    let walker = dir.join("walker.ffdb");
    json(&["bake", "data/synth/walk.bvh", "-o", &s(&walker), "--json"]);
    let run = dir.join("run");
    let summary = json(&[
        "simulate",
        &s(&walker),
        "--scenario",
        "data/scenarios/straight.json",
        "--out-dir",
        &s(&run),
        "--json",
        "--debug",
    ]);
    assert!(summary["frames"].as_u64().unwrap() > 0);
    assert!(run.join("summary.json").exists());
    // --debug: one row per search, every row as wide as the header.
    let searches = std::fs::read_to_string(run.join("searches.csv")).unwrap();
    let mut lines = searches.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert!(header.contains(&"outcome") && header.contains(&"trajectory_position_chosen"));
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 5, "{} searches", rows.len());
    for r in &rows {
        assert_eq!(r.split(',').count(), header.len(), "{r}");
    }
    let outcome = header.iter().position(|h| *h == "outcome").unwrap();
    let known = [
        "first",
        "transition",
        "same_frame",
        "continuing_cheaper",
        "nothing_cheaper",
        "no_match",
        "deferred",
        "invalid_query",
    ];
    for r in &rows {
        let o = r.split(',').nth(outcome).unwrap();
        assert!(known.contains(&o), "{o}");
    }
    assert!(
        rows.iter().any(|r| r.contains(",transition,walk,")),
        "{searches}"
    );
    let synth = json(&["synth", "--out-dir", &s(&dir.join("synth")), "--json"]);
    assert!(synth["clips"].as_array().unwrap().len() > 10);
    assert!(json(&["inspect", &s(&db), "--json"]).is_object());
    assert!(json(&["strides", "data/synth/walk.bvh", "--scale", "1", "--json"]).is_object());
    // Text output counts in the singular and plural right.
    let text = footfall(&["bake", "data/synth/walk.bvh", "-o", &s(&db)]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.starts_with("baked 1 clip, "), "{text}");
    // The demo writes where it is run (or where --out-dir says).
    let here = dir.join("elsewhere");
    std::fs::create_dir_all(&here).unwrap();
    let demo = Command::new(env!("CARGO_BIN_EXE_footfall"))
        .args(["demo", "--data"])
        .arg(repo().join("data/synth"))
        .current_dir(&here)
        .output()
        .unwrap();
    assert!(
        demo.status.success(),
        "{}",
        String::from_utf8_lossy(&demo.stderr)
    );
    assert!(here.join("target/footfall-demo/viewer.html").exists());
    std::fs::remove_dir_all(&dir).ok();
}
