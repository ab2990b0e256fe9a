//! Import benchmarks on real corpus files, read in place from `../shared/corpus`:
//!
//! * `parse_bvh`: BVH parsing throughput (criterion reports MB/s), on a long LAFAN1 take
//!   (ZYX, 22 joints, CRLF) and a Bandai take (ZXY, position channels on every joint).
//! * `fk`: batched SIMD forward kinematics against the per-frame reference on the same
//!   clip, in joint-frames per second.
//!
//! Run with `cargo bench --bench import`; the whole run takes well under two minutes.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use footfall::anim::PoseColumns;
use footfall::anim::fk::{forward_kinematics, forward_kinematics_per_frame};
use footfall::offline::bvh::parse_bvh;

const FILES: [&str; 2] = [
    "lafan1/walk4_subject1.bvh",
    "bandai/dataset-1/dataset-1_walk_not-confident_001.bvh",
];

fn corpus_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/corpus")
        .join(rel)
}

fn read(rel: &str) -> String {
    let path = corpus_file(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn short_name(rel: &str) -> &str {
    rel.rsplit('/').next().unwrap_or(rel)
}

fn bench_parse(c: &mut Criterion) {
    let mut group = c.benchmark_group("parse_bvh");
    for rel in FILES {
        let text = read(rel);
        group.throughput(Throughput::Bytes(text.len() as u64));
        group.bench_function(short_name(rel), |b| {
            b.iter(|| parse_bvh(black_box(&text), rel).expect("corpus file parses"))
        });
    }
    group.finish();
}

fn bench_fk(c: &mut Criterion) {
    let rel = FILES[0];
    let clip = parse_bvh(&read(rel), rel).expect("corpus file parses");
    let joint_frames = (clip.skeleton.joint_count() * clip.frames()) as u64;
    eprintln!(
        "fk on {}: {} joints x {} frames = {joint_frames} joint-frames",
        short_name(rel),
        clip.skeleton.joint_count(),
        clip.frames()
    );
    let mut group = c.benchmark_group("fk");
    group.throughput(Throughput::Elements(joint_frames));
    let mut model = PoseColumns::default();
    group.bench_function("batched", |b| {
        b.iter(|| {
            forward_kinematics(&clip.skeleton, black_box(&clip.local), &mut model);
            black_box(&model);
        })
    });
    let mut per_frame = Vec::new();
    group.bench_function("per_frame", |b| {
        b.iter(|| {
            forward_kinematics_per_frame(&clip.skeleton, black_box(&clip.local), &mut per_frame);
            black_box(&per_frame);
        })
    });
    group.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(20)
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_parse, bench_fk
}
criterion_main!(benches);
