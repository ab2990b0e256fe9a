//! Crowds inside a frame budget: 100, 1000 and 10 000 characters on random paths over a
//! heightfield, on a database baked from `../shared/corpus` (LAFAN1 and Bandai, mirrored).
//! In the same run, the naive baseline: every character searches on its own timer by brute
//! force, one at a time.
//!
//! `batched_budget_ik_only` skips the world joint positions an engine that skins from its
//! own pose does not need (only the legs and their ancestors are posed).
//!
//! Criterion measures the mean frame (`iter_custom` over whole frames); beside it the run
//! prints, per configuration, the median, 99th percentile and largest frame time against the
//! budget, searches run and deferred per frame and the longest wait.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::runtime::ground::{Heightfield, Interpolation};
use footfall::runtime::locomotion::{
    Crowd, Facing, Goal, LocomotionData, SearchStrategy, Settings,
};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::Vec3;

/// The frame budget of the aim (1000 characters in 2 ms on 2 cores).
const FRAME_BUDGET: Duration = Duration::from_millis(2);
/// The searches' share of it.
const SEARCH_BUDGET: Duration = Duration::from_micros(800);

fn database() -> Arc<Database> {
    let c = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus");
    let config = BakeConfig {
        mirror: true,
        // Search speed is measured on the whole corpus, skeletons mixed.
        allow_mixed_skeletons: true,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(&[c.join("lafan1"), c.join("bandai")], &config, &|| {}).unwrap();
    Arc::new(Database::from_bytes(&bytes).unwrap())
}

fn goal(seed: u64, area: f32) -> Goal {
    let mut rng = footfall::search::sample::XorShift::from_index(seed);
    let mut r = move || rng.unit();
    let mut p = Vec3::new((r() - 0.5) * area, 0.0, (r() - 0.5) * area);
    let mut a = r() * std::f32::consts::TAU;
    let mut points = vec![p];
    for _ in 0..12 {
        a += (r() - 0.5) * 1.5;
        p += Vec3::new(a.sin(), 0.0, a.cos()) * (3.0 + 4.0 * r());
        points.push(p);
    }
    Goal {
        path: Route::spline(&points, 0.2).unwrap(),
        facing: if r() < 0.15 {
            Facing::Target(points[points.len() / 2])
        } else {
            Facing::Path
        },
        speed: 0.9 + 0.8 * r(),
        stop_at_end: true,
    }
}

fn make(db: &Arc<Database>, n: usize, strategy: SearchStrategy, joints: bool) -> Crowd {
    let lib = LocomotionData::new(db.clone()).unwrap();
    let settings = Settings {
        strategy,
        joints,
        ..Settings::default()
    };
    let mut c = Crowd::new(lib, settings, 2, n).unwrap();
    let area = (n as f32).sqrt() * 4.0;
    for i in 0..n {
        c.spawn(goal(i as u64 + 7, area)).unwrap();
    }
    c
}

struct Frames {
    times: Vec<f64>,
    requests: Vec<usize>,
    deferred: Vec<usize>,
    longest_wait: u32,
}

fn step(c: &mut Crowd, ground: &Heightfield, budget: Budget, f: &mut Frames) -> Duration {
    let t = Instant::now();
    let s = c.update(1.0 / 60.0, ground, budget);
    let e = t.elapsed();
    f.times.push(e.as_secs_f64() * 1e3);
    f.requests.push(s.requests);
    f.deferred.push(s.deferred);
    f.longest_wait = f.longest_wait.max(s.longest_wait);
    e
}

fn report(name: &str, f: &mut Frames) {
    if f.times.is_empty() {
        // Filtered out of this run (`cargo bench --bench crowd -- NAME`).
        return;
    }
    let n = f.times.len();
    f.times.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| f.times[((n - 1) as f64 * p).round() as usize];
    let over = f
        .times
        .iter()
        .filter(|&&t| t > FRAME_BUDGET.as_secs_f64() * 1e3)
        .count();
    println!(
        "{name}: {n} frames: median {:.3} ms, p99 {:.3} ms, max {:.3} ms (budget {:.1} ms, {over} over); searches {:.1} per frame, deferred {:.1}, longest wait {} frames",
        q(0.5),
        q(0.99),
        f.times[n - 1],
        FRAME_BUDGET.as_secs_f64() * 1e3,
        f.requests.iter().sum::<usize>() as f64 / n as f64,
        f.deferred.iter().sum::<usize>() as f64 / n as f64,
        f.longest_wait
    );
}

fn crowds(c: &mut Criterion) {
    let db = database();
    let ground = Heightfield::from_fn(
        (-250.0, -250.0),
        1.0,
        501,
        501,
        Interpolation::Bilinear,
        |x, z| 0.4 * (0.21 * x).sin() * (0.17 * z).cos() + 0.15 * (0.5 * (x + z)).sin(),
    );
    let mut g = c.benchmark_group("crowd_frame");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(4));
    g.warm_up_time(Duration::from_millis(500));
    for n in [100usize, 1000, 10_000] {
        for (label, strategy, budget, joints) in [
            (
                "batched_budget",
                SearchStrategy::Batched,
                Budget::Time(SEARCH_BUDGET),
                true,
            ),
            (
                "batched_budget_ik_only",
                SearchStrategy::Batched,
                Budget::Time(SEARCH_BUDGET),
                false,
            ),
            (
                "naive_brute_force",
                SearchStrategy::NaiveBruteForce,
                Budget::Unlimited,
                true,
            ),
        ] {
            if n == 10_000 && strategy == SearchStrategy::NaiveBruteForce {
                // Seconds per frame: measured on 1000 already.
                continue;
            }
            if !joints && n != 1000 {
                continue;
            }
            let mut crowd = make(&db, n, strategy, joints);
            let mut frames = Frames {
                times: Vec::new(),
                requests: Vec::new(),
                deferred: Vec::new(),
                longest_wait: 0,
            };
            for _ in 0..30 {
                step(&mut crowd, &ground, budget, &mut frames);
            }
            frames.times.clear();
            frames.requests.clear();
            frames.deferred.clear();
            g.bench_with_input(BenchmarkId::new(label, n), &n, |b, _| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        total += step(&mut crowd, &ground, budget, &mut frames);
                    }
                    total
                })
            });
            report(&format!("{label}/{n}"), &mut frames);
            if label == "batched_budget" && n == 1000 {
                // The pose output a skinned mesh reads (every character's local pose into
                // the caller's buffers), against the frame it follows (timed here too when
                // the frame's benchmark was filtered out).
                while frames.times.len() < 30 {
                    step(&mut crowd, &ground, budget, &mut frames);
                }
                frames.times.sort_by(|a, b| a.total_cmp(b));
                let frame_median = frames.times[frames.times.len() / 2];
                let joints = crowd.data().max_joints();
                let (mut rot, mut pos) = (
                    vec![glam::Quat::IDENTITY; joints],
                    vec![glam::Vec3::ZERO; joints],
                );
                let ids: Vec<_> = crowd.ids().to_vec();
                let mut pose_ms = Vec::new();
                g.bench_with_input(BenchmarkId::new("pose_output", n), &n, |b, _| {
                    b.iter_custom(|iters| {
                        let t = Instant::now();
                        for _ in 0..iters {
                            for &id in &ids {
                                let written = crowd.local_pose(id, &mut rot, &mut pos).unwrap();
                                std::hint::black_box((written, &rot, &pos));
                            }
                        }
                        let e = t.elapsed();
                        pose_ms.push(e.as_secs_f64() * 1e3 / iters.max(1) as f64);
                        e
                    })
                });
                pose_ms.sort_by(|a, b| a.total_cmp(b));
                let Some(&pose) = pose_ms.get(pose_ms.len() / 2) else {
                    // Filtered out of this run (`-- crowd_frame/batched_budget/1000`).
                    continue;
                };
                println!(
                    "pose_output/{n}: {pose:.3} ms for every character's local pose, {:.1} % of the frame's median {frame_median:.3} ms",
                    100.0 * pose / frame_median
                );
            }
        }
    }
    g.finish();
}

criterion_group!(benches, crowds);
criterion_main!(benches);
