//! Database benchmarks:
//!
//! * `bake`: baking throughput (frames per second, frames baked: mirror images included) on
//!   the human clips of the corpus, read in place from `../shared/corpus` (LAFAN1, GAMES-105,
//!   CMU), plain and with `mirror = true`.
//! * `db_open`: `Database::open` (memory map, O(1) in frames) on a ~10 k-frame and a
//!   ~1 M-frame database side by side, then `from_bytes` (copies, so it scales with the
//!   file) and `verify` (checksums every byte: GB/s). Both databases are baked in the setup
//!   from the bundled synthetic biped clips, imported once and repeated, and written to
//!   temporary files that are removed at the end.
//!
//! Run with `cargo bench --bench database`; the whole run takes about two to three minutes
//! (most of it the setup bake of the 1 M-frame database).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_file, bake_imported, bake_to_bytes};
use footfall::offline::synth::standard_set;
use footfall::offline::{ImportOptions, ImportedClip, import_bvh};

/// The system allocator, counting the bytes held and their peak (for the bake's peak
/// memory, against the file it writes).
struct Counting;

static HELD: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to the system allocator with its own arguments; the
// counters are only statistics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as is.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = HELD.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(p, layout) };
        HELD.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Heap bytes held now.
fn held() -> usize {
    HELD.load(Ordering::Relaxed)
}

/// Runs `f` and returns its result and the most heap held while it ran, above `base` (a
/// value of [`held`] taken before `f`'s inputs were made, to count them too).
fn peak_during<T>(base: usize, f: impl FnOnce() -> T) -> (T, usize) {
    PEAK.store(held(), Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The human clips of the corpus (LAFAN1, GAMES-105, CMU), as folders.
fn human_inputs() -> Vec<PathBuf> {
    ["lafan1", "games105", "cmu"]
        .iter()
        .map(|d| repo().join("../shared/corpus").join(d))
        .collect()
}

fn bench_bake(c: &mut Criterion) {
    let inputs = human_inputs();
    let mut g = c.benchmark_group("bake");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for (name, mirror) in [("human", false), ("human_mirrored", true)] {
        let config = BakeConfig {
            mirror,
            allow_mixed_skeletons: true,
            ..Default::default()
        };
        let path = std::env::temp_dir().join(format!(
            "footfall-bench-bake-{name}-{}.ffdb",
            std::process::id()
        ));
        let (report, peak) = peak_during(held(), || {
            bake_file(&inputs, &path, &config, &|| {}).expect("corpus bakes")
        });
        std::fs::remove_file(&path).ok();
        eprintln!(
            "bake/{name}: {} clips, {} frames, {} dims, {:.1} MB; peak heap of a bake to a file {:.0} MB, {:.1}× the file",
            report.clips,
            report.frames,
            report.dims,
            report.bytes as f64 / 1e6,
            peak as f64 / 1e6,
            peak as f64 / report.bytes as f64
        );
        g.throughput(Throughput::Elements(report.frames as u64));
        g.bench_function(name, |b| {
            b.iter(|| bake_to_bytes(black_box(&inputs), &config, &|| {}).expect("corpus bakes"))
        });
    }
    g.finish();
}

/// The bundled biped clips, imported once.
fn synth_bipeds() -> Vec<ImportedClip> {
    standard_set()
        .iter()
        .filter(|s| !s.name.starts_with("dog"))
        .map(|s| {
            let path = repo().join(format!("data/synth/{}.bvh", s.name));
            import_bvh(&path, &ImportOptions::default())
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        })
        .collect()
}

/// A database of the bundled biped clips (`clips`, imported from `data/synth`) repeated
/// until it holds more than `min_frames` frames: baked as `footfall bake` does, from a folder
/// of BVH files (hard links to the bundled ones, one subfolder per copy) into a temporary
/// file, measuring the bake's peak heap. Its path and bytes.
fn bake_repeated(clips: &[ImportedClip], min_frames: usize, name: &str) -> (PathBuf, Vec<u8>) {
    let per_set: usize = clips.iter().map(|c| c.clip.frames()).sum();
    let copies = min_frames / per_set + 1;
    let tmp = std::env::temp_dir();
    let dir = tmp.join(format!("footfall-bench-{name}-bvh-{}", std::process::id()));
    for k in 0..copies {
        let sub = dir.join(format!("{k:04}"));
        std::fs::create_dir_all(&sub).unwrap();
        for c in clips {
            let from = repo().join(format!("data/synth/{}.bvh", c.clip.name));
            let to = sub.join(format!("{}.bvh", c.clip.name));
            if std::fs::hard_link(&from, &to).is_err() {
                std::fs::copy(&from, &to).unwrap_or_else(|e| panic!("{}: {e}", to.display()));
            }
        }
    }
    let path = tmp.join(format!("footfall-bench-{name}-{}.ffdb", std::process::id()));
    let start = Instant::now();
    let (report, peak) = peak_during(held(), || {
        bake_file(
            std::slice::from_ref(&dir),
            &path,
            &BakeConfig::default(),
            &|| {},
        )
        .expect("synthetic set bakes")
    });
    let seconds = start.elapsed().as_secs_f64();
    std::fs::remove_dir_all(&dir).ok();
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    eprintln!(
        "db_open/{name}: {} clips, {} frames, {:.1} MB (baked from {} BVH files in {seconds:.1} s, \
         {:.0} frames/s; peak heap {:.0} MB = {:.2}× the file)",
        report.clips,
        report.frames,
        bytes.len() as f64 / 1e6,
        copies * clips.len(),
        report.frames as f64 / seconds,
        peak as f64 / 1e6,
        peak as f64 / bytes.len() as f64,
    );
    (path, bytes)
}

/// A database of the bundled biped clips regenerated `seconds` long each, twice (36
/// clips, as many as the 10k database has), so it grows in frames and not in clips.
fn bake_long(seconds: f32, name: &str) -> (PathBuf, Vec<u8>) {
    let start = Instant::now();
    let mut clips = Vec::new();
    for copy in 0..2 {
        for mut spec in standard_set()
            .into_iter()
            .filter(|s| !s.name.starts_with("dog"))
        {
            spec.duration = seconds;
            spec.name = format!("{}_long{copy}", spec.name);
            let generated = footfall::offline::synth::generate(&spec).expect("synthetic clip");
            let imported = footfall::offline::import::import_clip(
                generated.clip,
                &spec.name,
                None,
                &ImportOptions {
                    scale_to_metres: Some(1.0),
                    ..Default::default()
                },
            )
            .expect("synthetic clip imports");
            clips.push(imported);
        }
    }
    let (bytes, report) = bake_imported(clips, &BakeConfig::default()).expect("long clips bake");
    let path =
        std::env::temp_dir().join(format!("footfall-bench-{name}-{}.ffdb", std::process::id()));
    std::fs::write(&path, &bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    eprintln!(
        "db_open/{name}: {} clips, {} frames, {:.1} MB (made and baked in {:.1} s)",
        report.clips,
        report.frames,
        bytes.len() as f64 / 1e6,
        start.elapsed().as_secs_f64()
    );
    (path, bytes)
}

fn bench_open(c: &mut Criterion) {
    let clips = synth_bipeds();
    let dbs = [
        ("10k", bake_repeated(&clips, 10_000, "10k")),
        ("1M", bake_repeated(&clips, 1_000_000, "1M")),
        // 36 clips of 463 s at 60 fps: a million frames, as many clips as the 10k one.
        ("1M_36_clips", bake_long(463.0, "1M_36_clips")),
    ];
    drop(clips);

    let mut g = c.benchmark_group("db_open");
    g.sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for (name, (path, _)) in &dbs {
        g.bench_function(format!("open_{name}"), |b| {
            b.iter(|| Database::open(black_box(path)).expect("baked database opens"))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("db_from_bytes");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    for (name, (_, bytes)) in &dbs {
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(format!("from_bytes_{name}"), |b| {
            b.iter(|| Database::from_bytes(black_box(bytes)).expect("baked database opens"))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("db_verify");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    for (name, (path, bytes)) in &dbs {
        // Mapped, as the runtime opens it; the warm-up faults every page in.
        let db = Database::open(path).expect("baked database opens");
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(format!("verify_{name}"), |b| {
            b.iter(|| black_box(&db).verify().expect("baked database verifies"))
        });
    }
    g.finish();

    for (_, (path, _)) in &dbs {
        std::fs::remove_file(path).ok();
    }
}

criterion_group!(benches, bench_bake, bench_open);
criterion_main!(benches);
