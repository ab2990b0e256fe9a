//! Search speed, every comparison in the same run: scalar brute force, SIMD brute force, the
//! pruned search, and the `kiddo` KD-tree as a peer (exact nearest neighbour on the same
//! weighted, normalised features); batch throughput on 1 and 2 threads; the time budget's
//! overrun; and how the cost grows with database size.
//!
//! Databases: the human clips of `../shared/corpus` mirrored, and synthetic databases of
//! 10 k, 100 k and 1 M frames made from the bundled biped clips.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_imported, bake_to_bytes};
use footfall::offline::{ImportOptions, import_bvh};
use footfall::search::sample::real_queries;
use footfall::search::{
    Budget, Filter, Kernel, Layout, Query, Request, Scratch, SearchResult, Searcher, brute_force,
    search,
};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

const K: usize = 33;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn corpus_db() -> Database {
    let c = repo().join("../shared/corpus");
    let inputs: Vec<PathBuf> = ["bandai", "lafan1", "cmu", "games105"]
        .iter()
        .map(|s| c.join(s))
        .collect();
    let config = BakeConfig {
        mirror: true,
        // Search speed is measured on the whole corpus, skeletons mixed.
        allow_mixed_skeletons: true,
        ..Default::default()
    };
    Database::from_bytes(&bake_to_bytes(&inputs, &config, &|| {}).unwrap().0).unwrap()
}

fn synthetic_db(frames: usize) -> Database {
    let clips: Vec<_> = std::fs::read_dir(repo().join("data/synth"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "bvh") && !p.to_string_lossy().contains("dog")
        })
        .map(|p| import_bvh(&p, &ImportOptions::default()).unwrap())
        .collect();
    let mut all = Vec::new();
    let mut n = 0;
    'outer: loop {
        for c in &clips {
            if n >= frames {
                break 'outer;
            }
            n += c.clip.frames();
            all.push(c.clone());
        }
    }
    Database::from_bytes(&bake_imported(all, &BakeConfig::default()).unwrap().0).unwrap()
}

/// Real queries: database frames with noise ±0.05.
fn queries(db: &Database, n: usize) -> Vec<Vec<f32>> {
    real_queries(db, n, 0.05, 0x9e37_79b9_7f4a_7c15, |_| true)
}

/// Real queries from the frames `from` accepts.
fn queries_where(db: &Database, n: usize, from: impl Fn(usize) -> bool) -> Vec<Vec<f32>> {
    real_queries(db, n, 0.05, 0x9e37_79b9_7f4a_7c15, from)
}

fn single(c: &mut Criterion, name: &str, db: &Database, with_scalar: bool) {
    let m = db.schema().default_multipliers();
    let active: Vec<usize> = (0..db.dims()).filter(|&d| m[d] > 0.0).collect();
    assert_eq!(active.len(), K, "kiddo peer needs {K} active dimensions");
    let filter = Filter::default();
    let qs = queries(db, 256);
    let mut s = Scratch::new(db.dims());
    let mut g = c.benchmark_group(format!("search/{name}"));
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    g.throughput(Throughput::Elements(1));
    let query = |i: usize| Query::new(&qs[i % qs.len()], &m, &filter);
    let mut i = 0;
    if with_scalar {
        g.bench_function("brute_force_scalar", |b| {
            b.iter(|| {
                i += 1;
                black_box(brute_force(db, Kernel::Scalar, &query(i), &mut s))
            })
        });
    }
    let k = Kernel::best();
    g.bench_function(format!("brute_force_{}", k.name()), |b| {
        b.iter(|| {
            i += 1;
            black_box(brute_force(db, k, &query(i), &mut s))
        })
    });
    g.bench_function("pruned", |b| {
        b.iter(|| {
            i += 1;
            black_box(search(db, k, &query(i), &mut s, Budget::Unlimited))
        })
    });
    // The peer: kiddo on the same points (the active dimensions, already weighted).
    let points: Vec<[f32; K]> = (0..db.frames())
        .map(|f| std::array::from_fn(|j| db.feature(f, active[j])))
        .collect();
    let tree: ImmutableKdTree<f32, K> = ImmutableKdTree::new_from_slice(&points).unwrap();
    let kq: Vec<[f32; K]> = qs
        .iter()
        .map(|q| std::array::from_fn(|j| q[active[j]]))
        .collect();
    // Same answers (up to ties and rounding) as ours.
    for (q, full) in kq.iter().zip(&qs).take(32) {
        let theirs = tree
            .query(q)
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        let ours = search(
            db,
            k,
            &Query::new(full, &m, &filter),
            &mut s,
            Budget::Unlimited,
        );
        let ours = ours.best().unwrap();
        assert!(
            (theirs.distance - ours.cost).abs() <= 1e-4 * ours.cost.max(1e-3),
            "{} vs {}",
            theirs.distance,
            ours.cost
        );
    }
    g.bench_function("kiddo_nearest_one", |b| {
        b.iter(|| {
            i += 1;
            black_box(
                tree.query(&kq[i % kq.len()])
                    .nearest_one::<SquaredEuclidean<f32>>()
                    .execute(),
            )
        })
    });
    g.finish();
}

fn batches(c: &mut Criterion, db: &Database) {
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let qs = queries(db, 1000);
    // Queries from frames the filter admits, as a character's are (it searches while a
    // foot is planted): the others look for their nearest admitted frame farther away.
    let admitted = queries_where(db, 1000, |f| filter.admits(db, f));
    let mut g = c.benchmark_group("batch/corpus");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    for threads in [1usize, 2] {
        let searcher = Searcher::new(threads, db.dims(), 1000).unwrap();
        for (set, n) in [("", 1usize), ("", 100), ("", 1000), ("admitted_", 1000)] {
            let qs = if set.is_empty() { &qs } else { &admitted };
            let reqs: Vec<Request> = qs[..n]
                .iter()
                .map(|q| Request {
                    query: Query::new(q, &m, &filter),
                    forced: false,
                    waited: 0,
                })
                .collect();
            let mut results = vec![SearchResult::Deferred; n];
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(
                BenchmarkId::new(format!("{set}{threads}_threads"), n),
                &n,
                |b, _| b.iter(|| searcher.search_batch(db, &reqs, &mut results, Budget::Unlimited)),
            );
        }
    }
    g.finish();

    // The 1 ms budget: how far past it a 1000-request batch runs (99th percentile).
    let searcher = Searcher::new(2, db.dims(), 1000).unwrap();
    let reqs: Vec<Request> = qs
        .iter()
        .enumerate()
        .map(|(i, q)| Request {
            query: Query::new(q, &m, &filter),
            forced: i % 10 == 0,
            waited: 0,
        })
        .collect();
    let mut results = vec![SearchResult::Deferred; reqs.len()];
    let mut overrun = Vec::new();
    let mut served = 0;
    for _ in 0..300 {
        let t = Instant::now();
        let st = searcher.search_batch(
            db,
            &reqs,
            &mut results,
            Budget::Time(Duration::from_millis(1)),
        );
        overrun.push(t.elapsed().as_secs_f64() * 1e6 - 1000.0);
        served += st.exact;
    }
    overrun.sort_by(f64::total_cmp);
    eprintln!(
        "budget 1 ms, 1000 requests, 2 threads: {:.0} served exactly per frame; overrun p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        served as f64 / 300.0,
        overrun[150],
        overrun[297],
        overrun[299]
    );
}

fn growth(c: &mut Criterion) {
    let dir = repo().join("target/bench-databases");
    std::fs::create_dir_all(&dir).unwrap();
    for frames in [10_000usize, 100_000, 1_000_000] {
        let db = synthetic_db(frames);
        let m = db.schema().default_multipliers();
        let filter = Filter::default();
        let qs = queries(&db, 256);
        let mut s = Scratch::new(db.dims());
        let k = Kernel::best();
        let mut i = 0;
        let mut g = c.benchmark_group("growth");
        g.sample_size(10)
            .measurement_time(Duration::from_secs(3))
            .warm_up_time(Duration::from_millis(500));
        g.throughput(Throughput::Elements(1));
        g.bench_with_input(
            BenchmarkId::new("brute_force", db.frames()),
            &frames,
            |b, _| {
                b.iter(|| {
                    i += 1;
                    black_box(brute_force(
                        &db,
                        k,
                        &Query::new(&qs[i % 256], &m, &filter),
                        &mut s,
                    ))
                })
            },
        );
        g.bench_with_input(BenchmarkId::new("pruned", db.frames()), &frames, |b, _| {
            b.iter(|| {
                i += 1;
                let q = Query::new(&qs[i % 256], &m, &filter);
                black_box(search(&db, k, &q, &mut s, Budget::Unlimited))
            })
        });
        g.finish();

        // From a file to the first answer: memory-map and check the database (the index is
        // baked in), then search once; against the same with the index built after the
        // open, as before it was baked (`with_index`: the build plus a copy of the file).
        let path = dir.join(format!("synthetic_{frames}.ffdb"));
        std::fs::write(&path, db.bytes()).unwrap();
        drop(db);
        let mut g = c.benchmark_group("open_and_first_query");
        g.sample_size(10)
            .measurement_time(Duration::from_secs(3))
            .warm_up_time(Duration::from_millis(300));
        // The first query of a database just opened.
        let first_query = |db: &Database| {
            let q = Query::new(&qs[0], &m, &filter);
            black_box(search(
                db,
                k,
                &q,
                &mut Scratch::new(db.dims()),
                Budget::Unlimited,
            ))
        };
        g.bench_with_input(BenchmarkId::new("baked_index", frames), &frames, |b, _| {
            b.iter(|| first_query(&Database::open(&path).unwrap()))
        });
        if frames <= 100_000 {
            g.bench_with_input(
                BenchmarkId::new("index_built_at_load", frames),
                &frames,
                |b, _| {
                    b.iter(|| {
                        let db = Database::open(&path).unwrap();
                        first_query(&db.with_index(Layout::KdTree).unwrap())
                    })
                },
            );
        }
        g.finish();
        if frames == 1_000_000 {
            let db = Database::open(&path).unwrap();
            single(c, "synthetic_1M", &db, false);
        }
    }
}

fn benches(c: &mut Criterion) {
    let db = corpus_db();
    eprintln!(
        "corpus database: {} frames, {} dims",
        db.frames(),
        db.dims()
    );
    single(c, "corpus", &db, true);
    batches(c, &db);
    growth(c);
}

criterion_group!(search_benches, benches);
criterion_main!(search_benches);
