//! Stride analysis throughput (frames per second) on corpus clips, and the runtime cost of
//! rebuilding a footbase from a stored sample.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use footfall::anim::stride::rebuild_footbase;
use footfall::offline::strides::{AnalysisOptions, analyse};
use footfall::offline::{ImportOptions, import_bvh};

fn corpus(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/corpus")
        .join(file)
}

fn analysis(c: &mut Criterion) {
    let mut g = c.benchmark_group("stride_analysis");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for file in ["lafan1/walk4_subject1.bvh", "mann_dog/D1_053_KAN01_001.bvh"] {
        let clip = import_bvh(&corpus(file), &ImportOptions::default()).unwrap();
        g.throughput(Throughput::Elements(clip.clip.frames() as u64));
        g.bench_function(file, |b| {
            b.iter(|| analyse(black_box(&clip), &AnalysisOptions::default()))
        });
    }
    g.finish();

    // Rebuilding every footbase of a clip from its samples: the per-frame runtime work of
    // stride retargeting.
    let clip = import_bvh(
        &corpus("lafan1/walk4_subject1.bvh"),
        &ImportOptions::default(),
    )
    .unwrap();
    let a = analyse(&clip, &AnalysisOptions::default());
    let n = clip.clip.frames();
    let mut g = c.benchmark_group("rebuild_footbase");
    g.measurement_time(Duration::from_secs(3)).sample_size(20);
    g.throughput(Throughput::Elements((n * a.footbase.len()) as u64));
    g.bench_function("all_samples", |b| {
        b.iter(|| {
            let mut acc = 0.0f32;
            for foot in 0..a.footbase.len() {
                for f in 0..n {
                    let s = a.trajectories.stride_of(foot, f);
                    let r = rebuild_footbase(
                        &a.strides.prev[s],
                        &a.strides.next[s],
                        a.trajectories.sample(foot, f),
                    );
                    acc += r.position.x + r.yaw;
                }
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, analysis);
criterion_main!(benches);
