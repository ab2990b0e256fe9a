//! Subcommands of the `footfall` binary.

/// `println!` that ends the program quietly when the reader of stdout has gone away
/// (`footfall inspect x.bvh | head`).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            panic!("cannot write to stdout: {e}");
        }
    }};
}

mod database;
mod demo;
mod inspect;
mod search;
mod simulate;
mod strides;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use footfall::Result;

/// footfall: character locomotion with feet that land where they should.
///
/// Conventions: the input (clip, database) is the first positional argument; `-o/--out`
/// names an output file, `--out-dir` an output folder; `--json` prints one JSON object
/// instead of text; `--scale` and `--rig` are the import options of every command that
/// reads BVH.
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
pub struct Args {
    #[command(subcommand)]
    command: Option<Command>,
}

/// How BVH files are read: the same flags on every command that imports.
#[derive(Debug, Clone, clap::Args)]
struct ImportArgs {
    /// Metres per file unit (default: guessed from the standing height).
    #[arg(long)]
    scale: Option<f32>,
    /// Rig file to use instead of leg detection.
    #[arg(long)]
    rig: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print a clip's skeleton, units, frame rate, legs and root motion, or a database's
    /// counts, sections, schema and feature statistics.
    Inspect {
        /// A BVH file or a `.ffdb` database.
        file: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        import: ImportArgs,
        /// For a database: also check every checksum.
        #[arg(long)]
        verify: bool,
    },
    /// Bake BVH and glTF files and folders into a motion-matching database.
    Bake {
        /// BVH or glTF files (one animation of a glTF file as `FILE.glb#Animation`), or
        /// folders (searched recursively).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Output `.ffdb` file.
        #[arg(short, long)]
        out: PathBuf,
        /// Bake configuration (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        import: ImportArgs,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a database's feature matrix as `.npy` (plus a `.json` with column names and the
    /// frame-to-clip mapping).
    ExportFeatures {
        /// The database.
        db: PathBuf,
        /// Output `.npy` file.
        #[arg(short, long)]
        out: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Search a database for the best frame of every query in a `.npy` file (rows in the
    /// exported feature space); writes `query,frame,cost,exact` per query.
    Search {
        /// The database.
        db: PathBuf,
        /// Queries: float32 `.npy`, one row per query.
        #[arg(long)]
        queries: PathBuf,
        /// Output CSV.
        #[arg(short, long)]
        out: PathBuf,
        /// Use the brute-force reference instead of the pruned search.
        #[arg(long)]
        brute_force: bool,
        /// Only frames where a transition is allowed (a foot planted, not in a clip's end).
        #[arg(long)]
        transitions: bool,
        /// Kernel: scalar, sse2, avx2, avx512 (default: the fastest available).
        #[arg(long)]
        kernel: Option<String>,
        /// Skip verifying the database's checksums first (they cost about 1 ms per 10 MB).
        #[arg(long)]
        no_verify: bool,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Measure search speed on a database: brute force, pruned, batches, budget.
    BenchSearch {
        /// The database.
        db: PathBuf,
    },
    /// Find a clip's footsteps and strides.
    Strides {
        /// A BVH file.
        file: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Write one row per frame and foot (progression, offsets) to this CSV file.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write a top-down SVG picture of footbase paths and footsteps.
        #[arg(long)]
        svg: Option<PathBuf>,
        #[command(flatten)]
        import: ImportArgs,
    },
    /// Generate the synthetic locomotion set with ground-truth footsteps.
    Synth {
        /// Output folder (the bundled set lives in data/synth).
        #[arg(long)]
        out_dir: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run a scenario (characters, paths, ground) on a database: writes root.csv, feet.csv,
    /// footsteps.csv, joints.csv (with --joints) and summary.json into the output folder.
    Simulate {
        /// The database.
        db: PathBuf,
        /// Scenario file (JSON).
        #[arg(long)]
        scenario: PathBuf,
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
        /// Feet as the clips have them: no footstep prediction, retargeting or IK (else
        /// the settings file's `mode`, retargeted by default).
        #[arg(long)]
        baseline: bool,
        /// Query trajectory samples at times instead of distances (else the settings
        /// file's `samples`, distances by default).
        #[arg(long)]
        time_samples: bool,
        /// Also write world joint positions (joints.csv).
        #[arg(long)]
        joints: bool,
        /// Worker threads (1 to 256).
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
        threads: u16,
        /// Settings (JSON, any subset of the fields of `runtime::locomotion::Settings`).
        #[arg(long)]
        settings: Option<PathBuf>,
        /// Skip verifying the database's checksums first (they cost about 1 ms per 10 MB).
        #[arg(long)]
        no_verify: bool,
        /// Also write a viewer (one HTML file) with this run and the other mode beside it.
        #[arg(long)]
        html: Option<PathBuf>,
        /// Print the run's summary as JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Record every search (outcome, cost by feature group against continuing,
        /// runners-up, filter) into searches.csv and, with --html, the viewer; slower.
        #[arg(long)]
        debug: bool,
        /// Also write every character's animation after IK into this folder, as
        /// `<name>.bvh` and `<name>.glb` (for Blender or any glTF viewer).
        #[arg(long)]
        export: Option<PathBuf>,
        /// Skin the exported glTF files (--export) and draw the viewer's characters
        /// (--html) with this character's meshes: the `.glb` the database was baked from.
        #[arg(long)]
        character: Option<PathBuf>,
    },
    /// The main job: run the pipeline on the bundled data and print what it finds.
    Demo {
        /// Folder of the bundled synthetic set (default: data/synth here, else of the
        /// checkout this binary was built from).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Output folder (default: target/footfall-demo under the current directory).
        #[arg(long)]
        out_dir: Option<PathBuf>,
    },
}

/// `n` and the noun, plural when `n` is not 1 ("1 frame", "2 frames").
pub fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// Prints `value` as pretty JSON (non-finite numbers are an error, not `null`).
fn print_json(value: &impl serde::Serialize) -> Result<()> {
    say!("{}", footfall::error::to_json_pretty(value)?);
    Ok(())
}

/// Runs the parsed command line.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Some(Command::Inspect {
            file,
            json,
            import,
            verify,
        }) => {
            if database::is_database(&file) {
                database::inspect(&file, json, verify)
            } else {
                inspect::run(&file, json, import.scale, import.rig)
            }
        }
        Some(Command::Bake {
            inputs,
            out,
            config,
            import,
            json,
        }) => database::bake(
            &out,
            config.as_deref(),
            &inputs,
            import.scale,
            import.rig,
            json,
        ),
        Some(Command::ExportFeatures { db, out, json }) => {
            database::export_features(&db, &out, json)
        }
        Some(Command::Search {
            db,
            queries,
            out,
            brute_force,
            transitions,
            kernel,
            no_verify,
            json,
        }) => search::search_file(
            &db,
            &queries,
            &out,
            search::SearchOptions {
                brute: brute_force,
                transitions,
                kernel: kernel.as_deref(),
                verify: !no_verify,
                json,
            },
        ),
        Some(Command::BenchSearch { db }) => search::bench(&db),
        Some(Command::Strides {
            file,
            json,
            csv,
            svg,
            import,
        }) => strides::run(
            &file,
            strides::Options {
                json,
                csv,
                svg,
                scale: import.scale,
                rig: import.rig,
            },
        ),
        Some(Command::Synth { out_dir, json }) => {
            let written = footfall::offline::synth::write_standard_set(&out_dir)?;
            let frames: usize = written.iter().map(|c| c.frames).sum();
            let plants: usize = written.iter().map(|c| c.plants).sum();
            if json {
                let clips: Vec<serde_json::Value> = written
                    .iter()
                    .map(|c| {
                        serde_json::json!({
                            "name": c.name, "frames": c.frames, "fps": c.fps,
                            "plants": c.plants, "description": c.description,
                        })
                    })
                    .collect();
                return print_json(&serde_json::json!({
                    "out_dir": out_dir.display().to_string(),
                    "frames": frames,
                    "plants": plants,
                    "clips": clips,
                }));
            }
            for c in &written {
                say!(
                    "{:18} {:5} frames @ {:3} fps  {:3} plants  {}",
                    c.name,
                    c.frames,
                    c.fps,
                    c.plants,
                    c.description
                );
            }
            say!(
                "wrote {} ({}, {} ground-truth plants) to {}",
                count(written.len(), "clip"),
                count(frames, "frame"),
                plants,
                out_dir.display()
            );
            Ok(())
        }
        Some(Command::Simulate {
            db,
            scenario,
            out_dir,
            baseline,
            time_samples,
            joints,
            threads,
            settings,
            no_verify,
            html,
            json,
            debug,
            export,
            character,
        }) => simulate::run(&simulate::Options {
            db: &db,
            scenario: &scenario,
            out: &out_dir,
            baseline,
            time_samples,
            joints,
            threads: threads.into(),
            settings: settings.as_deref(),
            verify: !no_verify,
            html: html.as_deref(),
            json,
            debug,
            export: export.as_deref(),
            character: character.as_deref(),
        }),
        Some(Command::Demo { data, out_dir }) => demo::run(
            &data.unwrap_or_else(demo::default_data_dir),
            &out_dir.unwrap_or_else(demo::default_out_dir),
        ),
        None => demo::run(&demo::default_data_dir(), &demo::default_out_dir()),
    }
}
