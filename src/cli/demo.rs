//! The main job (`cargo run --release`): runs the pipeline, as far as it is built, on the
//! bundled synthetic data and prints what it finds against the ground truth.

use std::path::Path;
use std::time::Instant;

use footfall::offline::strides::{AnalysisOptions, analyse};
use footfall::offline::synth::truth::{check_stance, match_plants, read_truth};
use footfall::offline::{ImportOptions, import_bvh};
use footfall::{Error, Result};

/// `data/synth` of the working directory, or of the checkout this binary was built from.
pub fn default_data_dir() -> std::path::PathBuf {
    let here = Path::new("data/synth");
    if here.is_dir() {
        here.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/synth")
    }
}

pub fn run(data: &Path) -> Result<()> {
    let started = Instant::now();
    let mut files: Vec<_> = std::fs::read_dir(data)
        .map_err(|e| Error::io(data, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "no .bvh files in {} (regenerate them with `footfall synth --out {}`)",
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
    let out_dir = data
        .parent()
        .and_then(Path::parent)
        .unwrap_or(Path::new("."))
        .join("target/footfall-demo");
    let db_path = out_dir.join("synth-biped.ffdb");
    let baked = Instant::now();
    let report = footfall::offline::bake::bake_file(
        &bipeds,
        &db_path,
        &footfall::offline::bake::BakeConfig {
            mirror: true,
            ..Default::default()
        },
        &|| {},
    )?;
    let bake_s = baked.elapsed().as_secs_f64();
    let opened = Instant::now();
    let db = footfall::db::Database::open(&db_path)?;
    let open_us = opened.elapsed().as_secs_f64() * 1e6;
    db.verify()?;
    say!(
        "\nBaked {} biped clips (mirrored: {} clips, {} frames, {} feature dimensions) into {} in {bake_s:.2} s:",
        bipeds.len(),
        report.clips,
        report.frames,
        report.dims,
        db_path.display()
    );
    say!(
        "  {:.1} MB ({:.0} bytes per frame), opened in {open_us:.0} µs, all checksums verified, poses within {:.3} mm.",
        report.bytes as f64 / 1e6,
        report.bytes as f64 / report.frames as f64,
        report.max_pose_error * 1000.0
    );

    // Search it: the pruned search against brute force on the database's own frames with
    // noise, transitions only.
    use footfall::search::{
        Filter, Kernel, Query, Scratch, SearchIndex, Unlimited, brute_force, search,
    };
    let built = Instant::now();
    let index = SearchIndex::new(&db);
    let index_ms = built.elapsed().as_secs_f64() * 1e3;
    let queries = super::search::real_queries(&db, 1000, 0.05, 11);
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let kernel = Kernel::best();
    let mut scratch = Scratch::new(db.dims());
    let (mut brute_s, mut pruned_s, mut same) = (0.0f64, 0.0f64, 0usize);
    for q in &queries {
        let query = Query {
            features: q,
            multipliers: &m,
            filter: &filter,
            current: None,
            transition_cost: 0.0,
        };
        let t = Instant::now();
        let a = brute_force(&db, kernel, &query, &mut scratch);
        brute_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let b = search(&db, &index, kernel, &query, &mut scratch, &mut Unlimited);
        pruned_s += t.elapsed().as_secs_f64();
        same += (a == b) as usize;
    }
    say!(
        "Searched it {} times ({} kernel, index built in {index_ms:.0} ms): brute force {:.1} µs, pruned {:.1} µs per query ({:.1}× faster), same answer {same}/{}.",
        queries.len(),
        kernel.name(),
        brute_s / queries.len() as f64 * 1e6,
        pruned_s / queries.len() as f64 * 1e6,
        brute_s / pruned_s.max(1e-12),
        queries.len()
    );
    say!("Next stages (locomotion along paths, crowds, viewer) are not built yet; see the README.");
    Ok(())
}
