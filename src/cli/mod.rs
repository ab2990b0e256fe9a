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
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
pub struct Args {
    #[command(subcommand)]
    command: Option<Command>,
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
        /// Metres per file unit (default: guessed from the standing height).
        #[arg(long)]
        scale: Option<f32>,
        /// Rig file to use instead of leg detection.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// For a database: also check every checksum.
        #[arg(long)]
        verify: bool,
    },
    /// Bake BVH files and folders into a motion-matching database.
    Bake {
        /// Output `.ffdb` file.
        #[arg(short, long)]
        out: PathBuf,
        /// Bake configuration (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// BVH files or folders (searched recursively).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
    /// Write a database's feature matrix as `.npy` (plus a `.json` with column names and the
    /// frame-to-clip mapping).
    ExportFeatures {
        /// The database.
        db: PathBuf,
        /// Output `.npy` file.
        #[arg(long)]
        out: PathBuf,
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
        #[arg(long)]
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
        /// Metres per file unit (default: guessed).
        #[arg(long)]
        scale: Option<f32>,
        /// Rig file to use instead of leg detection.
        #[arg(long)]
        rig: Option<PathBuf>,
    },
    /// Generate the synthetic locomotion set with ground-truth footsteps.
    Synth {
        /// Output folder (the bundled set lives in data/synth).
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a scenario (characters, paths, ground) on a database: writes root.csv, feet.csv,
    /// footsteps.csv, joints.csv (with --joints) and summary.json into OUT.
    Simulate {
        /// The database.
        #[arg(long)]
        db: PathBuf,
        /// Scenario file (JSON).
        #[arg(long)]
        scenario: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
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
    },
    /// The main job: run the pipeline on the bundled data and print what it finds.
    Demo {
        /// Folder of the bundled synthetic set (default: data/synth of this checkout).
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

/// Runs the parsed command line.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Some(Command::Inspect {
            file,
            json,
            scale,
            rig,
            verify,
        }) => {
            if database::is_database(&file) {
                database::inspect(&file, json, verify)
            } else {
                inspect::run(&file, json, scale, rig)
            }
        }
        Some(Command::Bake {
            out,
            config,
            inputs,
        }) => database::bake(&out, config.as_deref(), &inputs),
        Some(Command::ExportFeatures { db, out }) => database::export_features(&db, &out),
        Some(Command::Search {
            db,
            queries,
            out,
            brute_force,
            transitions,
            kernel,
            no_verify,
        }) => search::search_file(
            &db,
            &queries,
            &out,
            brute_force,
            transitions,
            kernel.as_deref(),
            !no_verify,
        ),
        Some(Command::BenchSearch { db }) => search::bench(&db),
        Some(Command::Strides {
            file,
            json,
            csv,
            svg,
            scale,
            rig,
        }) => strides::run(
            &file,
            strides::Options {
                json,
                csv,
                svg,
                scale,
                rig,
            },
        ),
        Some(Command::Synth { out }) => {
            let written = footfall::offline::synth::write_standard_set(&out)?;
            let frames: usize = written.iter().map(|c| c.frames).sum();
            let plants: usize = written.iter().map(|c| c.plants).sum();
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
                "wrote {} clips ({frames} frames, {plants} ground-truth plants) to {}",
                written.len(),
                out.display()
            );
            Ok(())
        }
        Some(Command::Simulate {
            db,
            scenario,
            out,
            baseline,
            time_samples,
            joints,
            threads,
            settings,
            no_verify,
            html,
        }) => simulate::run(&simulate::Options {
            db: &db,
            scenario: &scenario,
            out: &out,
            baseline,
            time_samples,
            joints,
            threads: threads.into(),
            settings: settings.as_deref(),
            verify: !no_verify,
            html: html.as_deref(),
        }),
        Some(Command::Demo { data }) => demo::run(&data.unwrap_or_else(demo::default_data_dir)),
        None => demo::run(&demo::default_data_dir()),
    }
}
