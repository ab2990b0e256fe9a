//! The main job (`cargo run --release`): runs the whole pipeline on the bundled synthetic
//! data — import, strides against the ground truth, bake (once), search against brute force,
//! then a crowd on terrain, retargeted and baseline — prints what it finds and writes the
//! viewer and plots to `target/footfall-demo/` under the current directory (or `--out-dir`).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use footfall::offline::strides::{AnalysisOptions, analyse};
use footfall::offline::synth::truth::{check_stance, match_plants, read_truth};
use footfall::offline::{ImportOptions, import_bvh};
use footfall::{Error, Result};

/// Bakes `inputs` into `db` unless `db` is newer than all of them and than this program
/// (a rebuilt footfall may bake differently) (`None`: reused).
fn bake_once(
    inputs: &[std::path::PathBuf],
    db: &Path,
) -> Result<Option<footfall::offline::bake::BakeReport>> {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let program = std::env::current_exe().ok();
    if let Some(t) = modified(db)
        && inputs.iter().all(|i| modified(i).is_some_and(|m| m <= t))
        && program
            .as_deref()
            .and_then(modified)
            .is_some_and(|m| m <= t)
        && footfall::db::Database::open(db).is_ok_and(|d| d.verify().is_ok())
    {
        return Ok(None);
    }
    footfall::offline::bake::bake_file(
        inputs,
        db,
        &footfall::offline::bake::BakeConfig {
            mirror: true,
            ..Default::default()
        },
        &|| {},
    )
    .map(Some)
}

/// `data/synth` of the working directory, or of the checkout this binary was built from.
pub fn default_data_dir() -> std::path::PathBuf {
    let here = Path::new("data/synth");
    if here.is_dir() {
        here.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/synth")
    }
}

/// `target/footfall-demo` under the current directory: the demo writes where it is run.
pub fn default_out_dir() -> std::path::PathBuf {
    Path::new("target/footfall-demo").to_path_buf()
}

pub fn run(data: &Path, out_dir: &Path) -> Result<()> {
    let started = Instant::now();
    let mut files: Vec<_> = std::fs::read_dir(data)
        .map_err(|e| Error::io(data, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "no .bvh files in {} (regenerate them with `footfall synth --out-dir {}`)",
            data.display(),
            data.display()
        )));
    }
    say!(
        "footfall: importing {} bundled clips from {}\n",
        files.len(),
        data.display()
    );
    say!(
        "{:18} {:>6} {:>4} {:>4} {:>7} {:>11} {:>8} {:>9} {:>10} {:>10}",
        "clip",
        "frames",
        "fps",
        "legs",
        "path m",
        "plants/truth",
        "strides",
        "plant mm",
        "rebuild mm",
        "stance mm"
    );
    let mut worst_slide = 0.0f32;
    let mut worst_rebuild = 0.0f32;
    let mut worst_plant = 0.0f32;
    let (mut found, mut expected, mut wrong) = (0usize, 0usize, 0usize);
    let mut total_frames = 0;
    for path in &files {
        let c = import_bvh(path, &ImportOptions::default())?;
        let truth = read_truth(&path.with_extension("footsteps.json"))?;
        let slide = check_stance(&c, &truth)?.max_slide;
        let a = analyse(&c, &AnalysisOptions::default());
        let m = match_plants(&a.plants, &truth);
        let mut rebuild = 0.0f32;
        for (foot, track) in a.footbase.iter().enumerate() {
            for f in 0..c.clip.frames() {
                rebuild =
                    rebuild.max((a.rebuild_own(foot, f).position - track.position[f]).length());
            }
        }
        worst_slide = worst_slide.max(slide);
        worst_rebuild = worst_rebuild.max(rebuild);
        worst_plant = worst_plant.max(m.worst_position);
        found += m.found;
        expected += m.expected;
        wrong += m.missing + m.extra;
        total_frames += c.clip.frames();
        say!(
            "{:18} {:>6} {:>4.0} {:>4} {:>7.2} {:>6}/{:<5} {:>8} {:>9.3} {:>10.4} {:>10.4}",
            c.clip.name,
            c.clip.frames(),
            c.clip.fps(),
            c.rig.legs.len(),
            c.root_motion.path_length(),
            m.found,
            m.expected,
            a.strides.len(),
            m.worst_position * 1000.0,
            rebuild * 1000.0,
            slide * 1000.0
        );
    }
    say!(
        "\n{total_frames} frames imported, legs found, root motion extracted and strides analysed in {:.2} s.",
        started.elapsed().as_secs_f64()
    );
    say!(
        "Plants: {found} found for {expected} in the ground truth ({wrong} missing or extra), worst position error {:.3} mm.",
        worst_plant * 1000.0
    );
    say!(
        "Footbase rebuilt from the clips' own footsteps: worst error {:.4} mm. Ground-truth pivots slide at most {:.4} mm in stance.",
        worst_rebuild * 1000.0,
        worst_slide * 1000.0
    );

    // Bake the bundled biped clips into a database, open it and check it.
    let bipeds: Vec<_> = files
        .iter()
        .filter(|p| {
            !p.file_stem()
                .is_some_and(|s| s.to_string_lossy().starts_with("dog"))
        })
        .cloned()
        .collect();
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let db_path = out_dir.join("synth-biped.ffdb");
    let baked = Instant::now();
    let report = bake_once(&bipeds, &db_path)?;
    let bake_s = baked.elapsed().as_secs_f64();
    let opened = Instant::now();
    let db = footfall::db::Database::open(&db_path)?;
    let open_us = opened.elapsed().as_secs_f64() * 1e6;
    db.verify()?;
    match report {
        Some(report) => say!(
            "\nBaked {} biped clips (mirrored: {} clips, {} frames, {} feature dimensions) into {} in {bake_s:.2} s:\n  {:.1} MB ({:.0} bytes per frame), opened in {open_us:.0} µs, all checksums verified, poses within {:.3} mm.",
            bipeds.len(),
            report.clips,
            report.frames,
            report.dims,
            db_path.display(),
            report.bytes as f64 / 1e6,
            report.bytes as f64 / report.frames as f64,
            report.max_pose_error * 1000.0
        ),
        None => say!(
            "\nReused {} (newer than the clips and this program): {} clips, {} frames; opened in {open_us:.0} µs, all checksums verified.",
            db_path.display(),
            db.clip_count(),
            db.frames()
        ),
    }
    // Search it: the pruned search against brute force on the database's own frames with
    // noise, transitions only.
    use footfall::search::{Budget, Filter, Kernel, Query, Scratch, brute_force, search};
    let queries = footfall::search::sample::real_queries(&db, 1000, 0.05, 11, |_| true);
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let kernel = Kernel::best();
    let mut scratch = Scratch::new(db.dims());
    let (mut brute_s, mut pruned_s, mut same) = (0.0f64, 0.0f64, 0usize);
    for q in &queries {
        let query = Query::new(q, &m, &filter);
        let t = Instant::now();
        let a = brute_force(&db, kernel, &query, &mut scratch);
        brute_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let b = search(&db, kernel, &query, &mut scratch, Budget::Unlimited);
        pruned_s += t.elapsed().as_secs_f64();
        same += (a == b) as usize;
    }
    say!(
        "Searched it {} times ({} kernel, the index baked in): brute force {:.1} µs, pruned {:.1} µs per query ({:.1}× faster), same answer {same}/{}.",
        queries.len(),
        kernel.name(),
        brute_s / queries.len() as f64 * 1e6,
        pruned_s / queries.len() as f64 * 1e6,
        brute_s / pruned_s.max(1e-12),
        queries.len()
    );
    crowd(data, out_dir, &Arc::new(db))?;
    say!(
        "\nDone in {:.1} s. Open {} in a browser to watch both runs side by side.",
        started.elapsed().as_secs_f64(),
        out_dir.join("viewer.html").display()
    );
    Ok(())
}

/// Frame budget of the demo crowd's searches.
const DEMO_BUDGET: std::time::Duration = std::time::Duration::from_millis(1);

/// Simulates the demo crowd (terrain, paths, stops, strafing) retargeted and baseline, prints
/// the comparison and writes the viewer and plots.
fn crowd(data: &Path, out_dir: &Path, db: &Arc<footfall::db::Database>) -> Result<()> {
    use footfall::runtime::locomotion::{Mode, Settings};
    use footfall::search::Budget;
    use footfall::sim::{self, Scenario};
    let scenario_path = data
        .parent()
        .unwrap_or(Path::new("."))
        .join("scenarios/demo_crowd.json");
    let scenario = Scenario::read(&scenario_path)?;
    let budget = Budget::Time(DEMO_BUDGET);
    let retargeted = Settings::default();
    let baseline = Settings {
        mode: Mode::Baseline,
        ..Settings::default()
    };
    // The timed runs write the CSV files and give the figures printed; they keep no frames
    // and record no searches (recording slows the frame).
    let output = |dir| sim::Output {
        export: false,
        dir: Some(dir),
        joints: true,
        keep: false,
        debug: false,
    };
    let (dir_a, dir_b) = (out_dir.join("retargeted"), out_dir.join("baseline"));
    let (rec, ground) = sim::run(db, &scenario, &retargeted, 2, &output(&dir_a), budget)?;
    let (rec_b, _) = sim::run(db, &scenario, &baseline, 2, &output(&dir_b), budget)?;
    let a = sim::measure(&rec, &scenario, &retargeted)?;
    let b = sim::measure(&rec_b, &scenario, &baseline)?;
    let budget_ms = DEMO_BUDGET.as_secs_f64() * 1e3;
    let times: Vec<f64> = rec.frame_seconds.iter().map(|s| s * 1e3).collect();
    let over = times.iter().filter(|&&t| t > budget_ms).count();
    let (deferred, requests, longest) = (rec.deferred, rec.requests, rec.longest_wait);
    say!(
        "\nSimulated {} for {:.0} s at {:.0} Hz on rolling terrain ({}): paths, stops at goals, strafing, walking backwards.",
        super::count(scenario.characters.len(), "character"),
        scenario.duration,
        1.0 / scenario.dt,
        scenario_path.display()
    );
    say!(
        "  frame time {:.3} ms median, {:.3} ms 99th percentile ({over} of {} frames took longer than the searches' budget of {budget_ms:.1} ms); {requests} searches, {deferred} deferred, longest wait {}",
        a.frame_ms_median,
        a.frame_ms_p99,
        times.len(),
        super::count(longest as usize, "frame")
    );
    say!("  {:32} {:>12} {:>12}", "", "retargeted", "baseline");
    let row = |name: &str, x: f64, y: f64| say!("  {name:32} {x:>12.3} {y:>12.3}");
    for (name, x, y) in sim::posed_rows(&a, &b) {
        row(name, x, y);
    }
    row(
        "path deviation RMS, mm",
        a.path_rms_m * 1e3,
        b.path_rms_m * 1e3,
    );
    row(
        "stop error (root), mm",
        a.stop_root_max_m.unwrap_or(0.0) * 1e3,
        b.stop_root_max_m.unwrap_or(0.0) * 1e3,
    );
    say!(
        "  footstep prediction: {:.1} mm mean over {} footsteps ({:.1} mm over the {} whose swing no transition interrupted)",
        a.prediction_mean_m * 1e3,
        a.footsteps.0,
        a.prediction_uninterrupted_mean_m * 1e3,
        a.footsteps.1
    );
    sim::write_summary(&dir_a, &a)?;
    sim::write_summary(&dir_b, &b)?;
    // The viewer's runs: the same again, untimed (no frame budget, so the same every time),
    // keeping every frame and recording every search for the search debugger, with the
    // figures of these runs in its panel.
    let keep = sim::Output {
        keep: true,
        debug: true,
        ..sim::Output::default()
    };
    let unlimited = Budget::Unlimited;
    let (view_a, _) = sim::run(db, &scenario, &retargeted, 2, &keep, unlimited)?;
    let (view_b, _) = sim::run(db, &scenario, &baseline, 2, &keep, unlimited)?;
    let (sum_a, sum_b) = (
        sim::measure(&view_a, &scenario, &retargeted)?,
        sim::measure(&view_b, &scenario, &baseline)?,
    );
    sim::viewer::write_viewer(
        &out_dir.join("viewer.html"),
        &scenario.name,
        &[
            sim::viewer::Run {
                title: "retargeted",
                recording: &view_a,
                summary: Some(&sum_a),
            },
            sim::viewer::Run {
                title: "baseline",
                recording: &view_b,
                summary: Some(&sum_b),
            },
        ],
        ground.as_ref(),
        None,
        2,
    )?;
    sim::plots::footsteps_svg(&out_dir.join("footsteps.svg"), &rec, &scenario.name)?;
    sim::plots::frame_time_svg(
        &out_dir.join("frame_times.svg"),
        &times,
        Some((budget_ms, "the searches' budget per frame")),
        &format!(
            "{}: time of each frame's update of {} characters (searches, motion, feet, IK)",
            scenario.name,
            scenario.characters.len()
        ),
    )?;
    say!(
        "  wrote {}: viewer.html, footsteps.svg, frame_times.svg, retargeted/ and baseline/ (CSV and summary.json)",
        out_dir.display()
    );
    Ok(())
}
