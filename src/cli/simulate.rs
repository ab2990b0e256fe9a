//! `footfall simulate`: run a scenario on a database and write what happened.

use std::path::Path;
use std::sync::Arc;

use footfall::Result;
use footfall::db::Database;
use footfall::runtime::locomotion::{Mode, Settings, TrajectorySamples};
use footfall::search::Budget;
use footfall::sim::{self, Scenario};

/// Options of one run.
pub struct Options<'a> {
    pub db: &'a Path,
    pub scenario: &'a Path,
    pub out: &'a Path,
    pub baseline: bool,
    pub time_samples: bool,
    pub joints: bool,
    pub threads: usize,
    pub settings: Option<&'a Path>,
    /// Verify the database's checksums first.
    pub verify: bool,
    pub html: Option<&'a Path>,
    /// Print the summary as JSON instead of text.
    pub json: bool,
    /// Record every search into searches.csv (and, with `html`, into the viewer).
    pub debug: bool,
    /// Write every character's animation after IK (BVH and glTF) into this folder.
    pub export: Option<&'a Path>,
    /// The source `.glb` whose meshes the exported glTF files and the viewer's characters
    /// are skinned with.
    pub character: Option<&'a Path>,
}

/// The glTF file the database's clips came from (clip names `FILE.glb#animation`), if any.
fn gltf_source(db: &Database) -> Option<String> {
    db.schema().clip_names.iter().find_map(|name| {
        let (file, _) = name.split_once('#')?;
        (file.ends_with(".glb") || file.ends_with(".gltf")).then(|| file.to_string())
    })
}

pub fn run(o: &Options) -> Result<()> {
    let db = Arc::new(Database::open(o.db)?);
    if o.verify {
        db.verify()?;
    }
    if o.character.is_some() && o.export.is_none() && o.html.is_none() {
        return Err(footfall::Error::InvalidArgument(
            "--character skins the files of --export and the viewer of --html: give one".into(),
        ));
    }
    let character = o
        .character
        .map(sim::export::SkinnedSource::read)
        .transpose()?;
    if let Some(c) = &character {
        // Said before the run, not after it.
        for s in &db.schema().skeletons {
            c.covers(s)?;
        }
    }
    if let (Some(_), None, Some(file)) = (o.html, o.character, gltf_source(&db)) {
        say!(
            "  (the database's clips came from {file}: --character {file} draws its mesh in the viewer)"
        );
    }
    let scenario = Scenario::read(o.scenario)?;
    let base = match o.settings {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| footfall::Error::io(p, e))?;
            serde_json::from_str(&text)
                .map_err(|e| footfall::Error::InvalidArgument(format!("{}: {e}", p.display())))?
        }
        None => Settings::default(),
    };
    // The flags ask for the baseline or time samples; without them the settings file's
    // `mode` and `samples` hold (retargeted and distance samples by default).
    let settings = Settings {
        mode: if o.baseline {
            Mode::Baseline
        } else {
            base.mode
        },
        samples: if o.time_samples {
            TrajectorySamples::Time
        } else {
            base.samples
        },
        ..base
    };
    let (rec, ground) = sim::run(
        &db,
        &scenario,
        &settings,
        o.threads,
        &sim::Output {
            dir: Some(o.out),
            joints: o.joints,
            keep: o.html.is_some(),
            debug: o.debug,
            export: o.export.is_some() || (o.html.is_some() && character.is_some()),
        },
        Budget::Unlimited,
    )?;
    if let Some(dir) = o.export {
        let files =
            sim::export::write_animations(dir, &rec, &db.schema().skeletons, character.as_ref())?;
        say!("exported {} files into {}", files.len(), dir.display());
    }
    let summary = sim::measure(&rec, &scenario, &settings)?;
    sim::write_summary(o.out, &summary)?;
    if let Some(html) = o.html {
        // The other mode beside it.
        let other = Settings {
            mode: match settings.mode {
                Mode::Retargeted => Mode::Baseline,
                Mode::Baseline => Mode::Retargeted,
            },
            ..settings.clone()
        };
        // (With --debug both record their searches: the viewer lists them.)
        let (rec2, _) = sim::run(
            &db,
            &scenario,
            &other,
            o.threads,
            &sim::Output {
                keep: true,
                debug: o.debug,
                export: character.is_some(),
                ..sim::Output::default()
            },
            Budget::Unlimited,
        )?;
        let summary2 = sim::measure(&rec2, &scenario, &other)?;
        let (a, b) = if settings.mode == Mode::Retargeted {
            ((&rec, &summary), (&rec2, &summary2))
        } else {
            ((&rec2, &summary2), (&rec, &summary))
        };
        sim::viewer::write_viewer(
            html,
            &scenario.name,
            &[
                sim::viewer::Run {
                    title: "retargeted",
                    recording: a.0,
                    summary: Some(a.1),
                },
                sim::viewer::Run {
                    title: "baseline",
                    recording: b.0,
                    summary: Some(b.1),
                },
            ],
            ground.as_ref(),
            character
                .as_ref()
                .map(|source| sim::viewer::Mesh {
                    source,
                    skeletons: &db.schema().skeletons,
                })
                .as_ref(),
            1,
        )?;
        if !o.json {
            say!("  wrote the viewer {}", html.display());
        }
    }
    if o.json {
        return super::print_json(&summary);
    }
    say!(
        "{}: {}, {} ({} mode, {} samples)",
        scenario.name,
        super::count(scenario.characters.len(), "character"),
        super::count(summary.frames, "frame"),
        summary.mode,
        summary.samples
    );
    say!(
        "  contact p99 {:.1} mm ({:.1} % over 1 cm)   planted slide {:.3} mean, {:.2} p99 mm/frame   penetration {:.2} %   bones within {:.2} mm   {:.2} transitions/s",
        summary.posed.contact_p99_m * 1e3,
        summary.posed.contact_over_1cm * 100.0,
        summary.posed.slide_mean_mm,
        summary.posed.slide_p99_mm,
        summary.posed.penetration * 100.0,
        summary.posed.bone_error_max_m * 1e3,
        summary.transitions_per_second
    );
    say!(
        "  weighted skate {:.3} mm/frame   prediction {:.1} mm mean, {:.1} mm max   path {:.1} mm RMS, {:.1} mm max",
        summary.skate_weighted_mm_per_frame,
        summary.prediction_mean_m * 1000.0,
        summary.prediction_max_m * 1000.0,
        summary.path_rms_m * 1000.0,
        summary.path_max_m * 1000.0
    );
    say!(
        "  {} footsteps, {} with uninterrupted swings: prediction {:.1} mm mean, {:.1} mm max",
        summary.footsteps.0,
        summary.footsteps.1,
        summary.prediction_uninterrupted_mean_m * 1000.0,
        summary.prediction_uninterrupted_max_m * 1000.0
    );
    if let (Some(r), Some(f)) = (summary.stop_root_max_m, summary.stop_feet_max_m) {
        say!(
            "  stop: root {:.1} mm, feet {:.1} mm from the path's end",
            r * 1000.0,
            f * 1000.0
        );
    }
    say!(
        "  trajectory error of the chosen frames {:.1} mm; {} transitions; frame {:.3} ms median",
        summary.trajectory_error_m * 1000.0,
        summary.transitions,
        summary.frame_ms_median
    );
    say!("  wrote {}", o.out.display());
    Ok(())
}
