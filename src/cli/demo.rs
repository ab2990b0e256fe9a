//! The main job (`cargo run --release`): runs the pipeline, as far as it is built, on the
//! bundled synthetic data and prints what it finds against the ground truth.

use std::path::Path;
use std::time::Instant;

use footfall::offline::synth::truth::{check_stance, read_truth};
use footfall::offline::{ImportOptions, import_bvh};
use footfall::{Error, Result};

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
        "{:18} {:>6} {:>4} {:>5} {:>8} {:>12} {:>7} {:>12}",
        "clip",
        "frames",
        "fps",
        "legs",
        "path m",
        "speed m/s",
        "plants",
        "max slide mm"
    );
    let mut worst_slide = 0.0f32;
    let mut total_frames = 0;
    for path in &files {
        let c = import_bvh(path, &ImportOptions::default())?;
        let truth = read_truth(&path.with_extension("footsteps.json"))?;
        let slide = check_stance(&c, &truth)?.max_slide;
        worst_slide = worst_slide.max(slide);
        total_frames += c.clip.frames();
        let speeds = c.root_motion.speeds();
        let vmax = speeds.iter().copied().fold(0.0f32, f32::max);
        let vmin = speeds.iter().copied().fold(f32::INFINITY, f32::min);
        let plants: usize = truth.feet.iter().map(|f| f.plants.len()).sum();
        say!(
            "{:18} {:>6} {:>4.0} {:>5} {:>8.2} {:>5.2}..{:<5.2} {:>7} {:>12.4}",
            c.clip.name,
            c.clip.frames(),
            c.clip.fps(),
            c.rig.legs.len(),
            c.root_motion.path_length(),
            vmin,
            vmax,
            plants,
            slide * 1000.0
        );
    }
    say!(
        "\n{} frames imported, legs found, root motion extracted in {:.2} s.",
        total_frames,
        started.elapsed().as_secs_f64()
    );
    say!(
        "Worst horizontal slide of a ground-truth pivot during stance: {:.4} mm (exact data: below 0.1 mm).",
        worst_slide * 1000.0
    );
    say!(
        "Next stages (stride analysis, database, search, locomotion) are not built yet; see the README."
    );
    Ok(())
}
