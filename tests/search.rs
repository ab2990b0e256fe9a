//! The search against its references: every kernel against a plain f64 computation, the
//! pruned search against brute force (same frame, same cost) on random and real queries with
//! random weights and filters, defined results for bad input, and batches within budgets.

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use footfall::db::Database;
use footfall::db::format::frame_flags;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::offline::synth::standard_set;
use footfall::search::index::BoxSet;
use footfall::search::index::build::{f16_down, f16_up};
use footfall::search::kernel::ActiveDims;
use footfall::search::sample::XorShift;
use footfall::search::{
    Budget, Filter, Kernel, Layout, Query, Request, Scratch, SearchResult, Searcher, Strides,
    brute_force, search,
};
use half::f16;
use proptest::prelude::*;

/// The bundled bipeds, mirrored (36 clips, 11 640 frames), baked once (KD-tree index),
/// and the same database with a temporal index (blocks of consecutive frames).
fn db() -> &'static (Database, Database) {
    static DB: OnceLock<(Database, Database)> = OnceLock::new();
    DB.get_or_init(|| {
        let inputs: Vec<PathBuf> = standard_set()
            .iter()
            .filter(|s| !s.name.starts_with("dog"))
            .map(|s| {
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("data/synth/{}.bvh", s.name))
            })
            .collect();
        let config = BakeConfig {
            mirror: true,
            ..Default::default()
        };
        let (bytes, _) = bake_to_bytes(&inputs, &config, &|| {}).unwrap();
        let db = Database::from_bytes(&bytes).unwrap();
        let kd = db.index();
        assert_eq!(kd.layout(), Layout::KdTree);
        let pca = kd
            .pca()
            .expect("default-weighted queries are bounded in principal axes");
        // Boxes over the frames the usual filters admit: transitions, and transitions
        // with each planted set of the two legs.
        assert_eq!(pca.conditions().count(), 4);
        let mut locomotion = Filter::transitions();
        locomotion.require_flags |= 1 << frame_flags::PLANTED_SHIFT;
        locomotion.forbid_flags |= 2 << frame_flags::PLANTED_SHIFT;
        assert_eq!(
            pca.boxes_for(&Filter::transitions()),
            BoxSet::Conditioned(0)
        );
        let planted = pca.boxes_for(&locomotion);
        let BoxSet::Conditioned(i) = planted else {
            panic!("{planted:?}")
        };
        let c = pca.conditions().nth(i).unwrap();
        assert!(c.require & (1 << frame_flags::PLANTED_SHIFT) != 0, "{c:?}");
        assert_eq!(pca.boxes_for(&Filter::default()), BoxSet::Principal);
        let temporal = db.with_index(Layout::Temporal).unwrap();
        assert!(temporal.index().pca().is_none());
        assert_eq!(temporal.index().layout(), Layout::Temporal);
        (db, temporal)
    })
}

type Rng = XorShift;

/// A random query and multipliers (a fifth of them 0) for the kernel tests.
fn random_query(rng: &mut Rng, dims: usize) -> (Vec<f32>, Vec<f32>) {
    let q = (0..dims).map(|_| (rng.unit() - 0.5) * 4.0).collect();
    let m = (0..dims)
        .map(|_| {
            if rng.unit() < 0.2 {
                0.0
            } else {
                rng.unit() * 2.0
            }
        })
        .collect();
    (q, m)
}

#[test]
fn every_kernel_matches_a_plain_f64_sum() {
    let (db, _) = db();
    let mut rng = Rng::new(99);
    let dims = db.dims();
    // The stored features: block-major in the index's slot and dimension order.
    let index = db.index();
    let (features, order, slot_frame) = (index.features(), index.dim_order(), index.slot_frame());
    let strides = Strides {
        dim: 16,
        block: 16 * dims,
    };
    let spread: Vec<f32> = order.iter().map(|&d| db.dim_spread()[d as usize]).collect();
    let mut active = ActiveDims::default();
    let mut out = [0.0f32; 16];
    let kernels: Vec<Kernel> = Kernel::available().collect();
    assert!(kernels.contains(&Kernel::Scalar) && kernels.contains(&Kernel::Sse2));
    println!(
        "kernels on this machine: {:?}",
        kernels.iter().map(|k| k.name()).collect::<Vec<_>>()
    );
    for _ in 0..300 {
        let (q, m) = random_query(&mut rng, dims);
        // The query at the index's positions.
        let (qp, mp): (Vec<f32>, Vec<f32>) = order
            .iter()
            .map(|&d| (q[d as usize], m[d as usize]))
            .unzip();
        active.set(&qp, &mp, &spread);
        let block = rng.below(db.padded_frames() / 16);
        // Each slot's frame read through the database's own accessor (padding slots: 0).
        let reference: Vec<f64> = (0..16)
            .map(|i| {
                let frame = slot_frame[block * 16 + i];
                (0..dims)
                    .map(|d| {
                        let v = if frame == u32::MAX {
                            0.0
                        } else {
                            db.feature(frame as usize, d)
                        };
                        let x = v as f64 - q[d] as f64;
                        m[d] as f64 * x * x
                    })
                    .sum()
            })
            .collect();
        let mut scalar = [0.0f32; 16];
        Kernel::Scalar.block_costs(
            features,
            strides,
            block,
            &active,
            f32::INFINITY,
            &mut scalar,
        );
        for &k in &kernels {
            assert!(k.block_costs(features, strides, block, &active, f32::INFINITY, &mut out));
            for i in 0..16 {
                let err = (out[i] as f64 - reference[i]).abs();
                assert!(
                    err <= 1e-5 * reference[i].max(1.0),
                    "{}: {} vs {}",
                    k.name(),
                    out[i],
                    reference[i]
                );
            }
            if k == Kernel::Sse2 {
                assert_eq!(out, scalar, "sse2 and scalar compute the same unfused sums");
            }
            // The early exit only fires when every frame is above the bound.
            let bound = reference.iter().copied().fold(f64::INFINITY, f64::min) as f32 * 0.5;
            let any = k.block_costs(features, strides, block, &active, bound, &mut out);
            assert!(!any || reference.iter().any(|&r| r as f32 <= bound * 1.0001));
            let bound =
                reference.iter().copied().fold(f64::INFINITY, f64::min) as f32 * 1.001 + 1e-6;
            assert!(
                k.block_costs(features, strides, block, &active, bound, &mut out),
                "{}",
                k.name()
            );
        }
    }
}

#[test]
fn every_kernel_bounds_boxes_like_a_plain_f64_sum() {
    let (db, _) = db();
    let mut rng = Rng::new(7);
    let dims = db.dims();
    let index = db.index();
    let level = index.boxes(BoxSet::Original, 0);
    let groups = level.nodes.div_ceil(16);
    let mut active = ActiveDims::default();
    let mut out = [0.0f32; 16];
    for _ in 0..300 {
        let (q, m) = random_query(&mut rng, dims);
        // Positions in the index's dimension order hold these multipliers.
        active.set(&q, &m, db.dim_spread());
        let g = rng.below(groups);
        let base = g * dims * 16;
        let reference: Vec<f64> = (0..16)
            .map(|i| {
                (0..dims)
                    .map(|d| {
                        let (lo, hi) = (
                            f32::from(level.lo[base + d * 16 + i]),
                            f32::from(level.hi[base + d * 16 + i]),
                        );
                        if lo > hi {
                            return f64::INFINITY * m[d] as f64;
                        }
                        let gap = (lo as f64 - q[d] as f64)
                            .max(q[d] as f64 - hi as f64)
                            .max(0.0);
                        m[d] as f64 * gap * gap
                    })
                    .sum::<f64>()
            })
            .collect();
        for k in Kernel::available() {
            assert!(k.box_bounds(level.lo, level.hi, base, &active, f32::INFINITY, &mut out));
            for i in 0..16 {
                let r = reference[i];
                if r.is_nan() || r.is_infinite() {
                    assert!(
                        out[i].is_infinite() || r.is_nan(),
                        "{}: empty box",
                        k.name()
                    );
                    continue;
                }
                assert!(
                    (out[i] as f64 - r).abs() <= 1e-5 * r.max(1.0),
                    "{}: {} vs {r}",
                    k.name(),
                    out[i]
                );
            }
            // The early exit fires only when every bound is above the limit.
            let low = reference.iter().copied().fold(f64::INFINITY, f64::min);
            if low.is_finite() {
                let limit = (low * 1.001 + 1e-6) as f32;
                assert!(k.box_bounds(level.lo, level.hi, base, &active, limit, &mut out));
                let any = k.box_bounds(
                    level.lo,
                    level.hi,
                    base,
                    &active,
                    (low * 0.5) as f32,
                    &mut out,
                );
                assert!(!any || low == 0.0, "{}", k.name());
            }
        }
    }
}

/// A random filter over the database's channels.
fn random_filter(rng: &mut Rng, frames: usize, tags: usize) -> Filter {
    let mut f = Filter::default();
    if rng.unit() < 0.5 {
        f.require_flags |= frame_flags::TRANSITION_ALLOWED;
    }
    if rng.unit() < 0.5 {
        f.forbid_flags |= frame_flags::END_ZONE;
    }
    if rng.unit() < 0.3 {
        f.forbid_flags |= frame_flags::MIRRORED;
    }
    let r = rng.unit();
    if r < 0.2 {
        f.require_flags |= 1 << (frame_flags::PLANTED_SHIFT + rng.below(2) as u32);
    } else if r < 0.5 {
        // Exactly one planted set, as locomotion asks (the index keeps boxes for these).
        let set = 1 + rng.below(3) as u32;
        f.require_flags |= set << frame_flags::PLANTED_SHIFT;
        f.forbid_flags |= (3 & !set) << frame_flags::PLANTED_SHIFT;
    }
    if rng.unit() < 0.3 {
        f.any_tags = 1 << rng.below(tags);
    }
    if rng.unit() < 0.2 {
        f.forbid_tags = 1 << rng.below(tags);
    }
    if rng.unit() < 0.3 {
        f.stop_distance = (rng.unit() * 3.0)..f32::INFINITY;
    }
    if rng.unit() < 0.2 {
        f.speed = (rng.unit() * 1.5)..(1.5 + rng.unit() * 4.0);
    }
    if rng.unit() < 0.4 {
        let c = rng.below(frames) as u32;
        f.exclude[0] = c.saturating_sub(20)..c + 20;
    }
    f
}

fn check_exact(seed: u64, queries: usize, real: bool) -> usize {
    let (db, temporal) = db();
    let mut rng = Rng::new(seed | 1);
    let dims = db.dims();
    let frames = db.frames();
    let mut s = Scratch::new(dims);
    let mut found = 0;
    for _ in 0..queries {
        let q: Vec<f32> = if real {
            let f = rng.below(frames);
            (0..dims)
                .map(|d| db.feature(f, d) + (rng.unit() - 0.5) * 0.2)
                .collect()
        } else {
            (0..dims).map(|_| (rng.unit() - 0.5) * 6.0).collect()
        };
        // Half the queries use the schema's default multipliers (the index bounds those with
        // principal-axis boxes), half random ones (original-space boxes).
        let m: Vec<f32> = if rng.unit() < 0.5 {
            db.schema().default_multipliers()
        } else {
            (0..dims)
                .map(|_| {
                    if rng.unit() < 0.15 {
                        0.0
                    } else {
                        rng.unit() * 3.0
                    }
                })
                .collect()
        };
        let filter = random_filter(&mut rng, frames, db.schema().tags.len());
        let current = (rng.unit() < 0.5).then(|| rng.below(frames) as u32);
        let transition_cost = if rng.unit() < 0.5 {
            rng.unit() * 0.5
        } else {
            0.0
        };
        // A third of the queries only take frames up to a cost (often none: NoMatch).
        let max_cost = if rng.unit() < 0.33 {
            rng.unit() * 3.0
        } else {
            f32::INFINITY
        };
        let query = Query {
            features: &q,
            multipliers: &m,
            filter: &filter,
            current,
            transition_cost,
            max_cost,
        };
        for k in Kernel::available() {
            let reference = brute_force(db, k, &query, &mut s);
            for index in [db, temporal] {
                let pruned = search(index, k, &query, &mut s, Budget::Unlimited);
                assert_eq!(
                    pruned,
                    reference,
                    "{} {:?}: {query:?}",
                    k.name(),
                    index.index().layout()
                );
            }
            if reference.best().is_some() {
                found += 1;
            }
        }
    }
    found
}

proptest! {
    /// Half-precision box edges round outwards, to the nearest value on their side.
    #[test]
    fn box_edges_round_outwards(x in prop_oneof![
        any::<f32>().prop_filter("not NaN", |v| !v.is_nan()),
        -1e-6f32..1e-6,
        -70000.0f32..70000.0,
    ]) {
        let (lo, hi) = (f16_down(x), f16_up(x));
        prop_assert!(f32::from(lo) <= x && x <= f32::from(hi), "{x}: {lo} {hi}");
        // Tight: the next value outwards of each would be on the wrong side... inwards.
        if f32::from(lo) < x {
            let next = f16::from_bits(if lo.to_bits() & 0x8000 == 0 { lo.to_bits() + 1 }
                else if lo.to_bits() == 0x8000 { 1 } else { lo.to_bits() - 1 });
            prop_assert!(f32::from(next) > x, "{x}: {lo} not the largest below");
        }
        if f32::from(hi) > x {
            let prev = f16::from_bits(if hi.to_bits() & 0x8000 != 0 { hi.to_bits() + 1 }
                else if hi.to_bits() == 0 { 0x8001 } else { hi.to_bits() - 1 });
            prop_assert!(f32::from(prev) < x, "{x}: {hi} not the smallest above");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 50, ..ProptestConfig::default() })]

    /// 50 cases × 200 random queries (10 000), random weights and filters, every kernel,
    /// both block layouts: the pruned search returns brute force's frame and cost.
    #[test]
    fn pruned_equals_brute_force_on_random_queries(seed in any::<u64>()) {
        check_exact(seed, 200, false);
    }

    /// The same for 10 000 real queries: the database's own frames with noise.
    #[test]
    fn pruned_equals_brute_force_on_real_queries(seed in any::<u64>()) {
        let found = check_exact(seed, 200, true);
        prop_assert!(found > 0);
    }
}

/// Queries that are exactly a frame, with a transition cost far above the costs: many
/// frames then tie once the bias is added (`cost + bias` rounds to the same value), and the
/// lowest such frame must win in the pruned search as in brute force.
#[test]
fn ties_under_a_large_transition_cost_go_to_the_lowest_frame() {
    let (db, temporal) = db();
    let m = db.schema().default_multipliers();
    let filter = Filter::default();
    let mut s = Scratch::new(db.dims());
    let mut ties = 0;
    for (f, nudge) in (0..db.frames())
        .step_by(97)
        .flat_map(|f| [(f, 0.0), (f, 1e-6)])
    {
        // The frame itself, and a near-duplicate (rounding in the rotated bounds matters
        // most when the best cost is tiny).
        let q: Vec<f32> = (0..db.dims())
            .map(|d| db.feature(f, d) + nudge * ((d % 3) as f32 - 1.0))
            .collect();
        for transition_cost in [0.0, 1.0, 1e3, 1e6] {
            let query = Query {
                features: &q,
                multipliers: &m,
                filter: &filter,
                current: None,
                transition_cost,
                max_cost: f32::INFINITY,
            };
            for k in Kernel::available() {
                let reference = brute_force(db, k, &query, &mut s);
                if nudge == 0.0 && reference.best().is_some_and(|b| (b.frame as usize) < f) {
                    ties += 1;
                }
                for index in [db, temporal] {
                    let pruned = search(index, k, &query, &mut s, Budget::Unlimited);
                    assert_eq!(
                        pruned,
                        reference,
                        "{} frame {f} bias {transition_cost}",
                        k.name()
                    );
                }
            }
        }
    }
    // Some queries did tie with a lower frame (else the test tests nothing).
    assert!(ties > 0);
}

#[test]
fn bad_queries_and_empty_filters_have_defined_results() {
    let (db, _) = db();
    let dims = db.dims();
    let m = db.schema().default_multipliers();
    let q = vec![0.0f32; dims];
    let mut s = Scratch::new(dims);
    let run = |query: &Query, s: &mut Scratch| {
        let a = brute_force(db, Kernel::best(), query, s);
        let b = search(db, Kernel::best(), query, s, Budget::Unlimited);
        assert_eq!(a, b);
        a
    };
    let all = Filter::default();
    let base = Query {
        features: &q,
        multipliers: &m,
        filter: &all,
        current: None,
        transition_cost: 0.0,
        max_cost: f32::INFINITY,
    };
    assert!(matches!(
        run(&base, &mut s),
        SearchResult::Found { exact: true, .. }
    ));
    let mut nan = q.clone();
    nan[3] = f32::NAN;
    assert_eq!(
        run(
            &Query {
                features: &nan,
                ..base
            },
            &mut s
        ),
        SearchResult::InvalidQuery
    );
    let short = vec![0.0f32; dims - 1];
    assert_eq!(
        run(
            &Query {
                features: &short,
                ..base
            },
            &mut s
        ),
        SearchResult::InvalidQuery
    );
    let mut neg = m.clone();
    neg[0] = -1.0;
    assert_eq!(
        run(
            &Query {
                multipliers: &neg,
                ..base
            },
            &mut s
        ),
        SearchResult::InvalidQuery
    );
    assert_eq!(
        run(
            &Query {
                current: Some(db.frames() as u32),
                ..base
            },
            &mut s
        ),
        SearchResult::InvalidQuery
    );
    assert_eq!(
        run(
            &Query {
                max_cost: f32::NAN,
                ..base
            },
            &mut s
        ),
        SearchResult::InvalidQuery
    );
    // A bound no frame meets: no match, exactly; a bound at the best cost keeps it.
    for max_cost in [f32::NEG_INFINITY, -1.0, 0.0] {
        let r = run(&Query { max_cost, ..base }, &mut s);
        assert!(
            r == SearchResult::NoMatch { exact: true } || r.best().is_some_and(|b| b.cost <= 0.0),
            "{max_cost}: {r:?}"
        );
    }
    let best = run(&base, &mut s).best().unwrap();
    assert_eq!(
        run(
            &Query {
                max_cost: best.cost,
                ..base
            },
            &mut s
        )
        .best(),
        Some(best)
    );
    // A filter nothing passes: no match, exactly.
    let none = Filter {
        require_tags: u64::MAX,
        ..Filter::default()
    };
    assert_eq!(
        run(
            &Query {
                filter: &none,
                ..base
            },
            &mut s
        ),
        SearchResult::NoMatch { exact: true }
    );
    // All multipliers zero: every frame costs 0; the lowest frame that passes wins.
    let zero = vec![0.0f32; dims];
    let r = run(
        &Query {
            multipliers: &zero,
            ..base
        },
        &mut s,
    );
    assert_eq!(r.best().unwrap().frame, 0);
    // A high transition cost keeps the current frame.
    let r = run(
        &Query {
            current: Some(1234),
            transition_cost: 1e6,
            max_cost: f32::INFINITY,
            ..base
        },
        &mut s,
    );
    assert_eq!(r.best().unwrap().frame, 1234);
    // The current frame seeds the search: querying its own features returns it at cost 0.
    let own: Vec<f32> = (0..dims).map(|d| db.feature(777, d)).collect();
    let r = run(
        &Query {
            features: &own,
            current: Some(777),
            ..base
        },
        &mut s,
    );
    assert_eq!(r.best().unwrap().frame, 777);
    assert_eq!(r.best().unwrap().cost, 0.0);
    // A search cut short says so.
    let r = search(db, Kernel::best(), &base, &mut s, Budget::Blocks(1));
    assert!(!r.is_exact());
    // A time budget already spent stops at the first block; a generous one completes,
    // with brute force's answer.
    let r = search(
        db,
        Kernel::best(),
        &base,
        &mut s,
        Budget::Time(Duration::ZERO),
    );
    assert!(!r.is_exact());
    let r = search(
        db,
        Kernel::best(),
        &base,
        &mut s,
        Budget::Time(Duration::from_secs(60)),
    );
    assert_eq!(r, brute_force(db, Kernel::best(), &base, &mut s));
}

fn requests<'a>(queries: &'a [Vec<f32>], m: &'a [f32], filter: &'a Filter) -> Vec<Request<'a>> {
    queries
        .iter()
        .enumerate()
        .map(|(i, q)| Request {
            query: Query {
                features: q,
                multipliers: m,
                filter,
                current: None,
                transition_cost: 0.0,
                max_cost: f32::INFINITY,
            },
            forced: i % 5 == 0,
            waited: (i % 3) as u32,
        })
        .collect()
}

#[test]
fn batches_match_single_searches_and_respect_budgets_and_priorities() {
    let (db, _) = db();
    let dims = db.dims();
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let mut rng = Rng::new(5);
    let queries: Vec<Vec<f32>> = (0..200)
        .map(|_| {
            let f = rng.below(db.frames());
            (0..dims)
                .map(|d| db.feature(f, d) + (rng.unit() - 0.5) * 0.1)
                .collect()
        })
        .collect();
    let reqs = requests(&queries, &m, &filter);
    let mut s = Scratch::new(dims);
    let single: Vec<SearchResult> = reqs
        .iter()
        .map(|r| search(db, Kernel::best(), &r.query, &mut s, Budget::Unlimited))
        .collect();
    for threads in [1, 2] {
        let searcher = Searcher::new(threads, dims, 200).unwrap();
        let mut results = vec![SearchResult::Deferred; reqs.len()];
        let stats = searcher.search_batch(db, &reqs, &mut results, Budget::Unlimited);
        assert_eq!(results, single, "{threads} threads");
        assert_eq!(stats.exact, reqs.len());
        // A work budget: forced requests come first; nothing is lost, only deferred.
        let mut results = vec![SearchResult::Deferred; reqs.len()];
        let stats = searcher.search_batch(db, &reqs, &mut results, Budget::Blocks(300));
        assert!(stats.blocks <= 300 + 64 * threads as u64, "{stats:?}");
        assert_eq!(stats.exact + stats.approximate + stats.deferred, reqs.len());
        assert!(
            stats.deferred > 0,
            "the budget is small enough to defer some: {stats:?}"
        );
        let forced_done = reqs
            .iter()
            .zip(&results)
            .filter(|(r, res)| r.forced && **res != SearchResult::Deferred)
            .count();
        let unforced_done = reqs
            .iter()
            .zip(&results)
            .filter(|(r, res)| !r.forced && **res != SearchResult::Deferred)
            .count();
        if unforced_done > 0 {
            assert_eq!(
                forced_done,
                reqs.iter().filter(|r| r.forced).count(),
                "forced first"
            );
        }
        for (res, exact) in results.iter().zip(&single) {
            if res.is_exact() {
                assert_eq!(res, exact);
            }
        }
    }
    // Serving deferred requests next frame (waiting longest first) eventually serves all.
    let searcher = Searcher::new(1, dims, 200).unwrap();
    let mut waited = vec![0u32; reqs.len()];
    let mut done = vec![false; reqs.len()];
    for frame in 0..100 {
        let pending: Vec<usize> = (0..reqs.len()).filter(|&i| !done[i]).collect();
        if pending.is_empty() {
            assert!(frame > 1);
            break;
        }
        let batch: Vec<Request> = pending
            .iter()
            .map(|&i| Request {
                waited: waited[i],
                forced: false,
                ..reqs[i]
            })
            .collect();
        let mut results = vec![SearchResult::Deferred; batch.len()];
        searcher.search_batch(db, &batch, &mut results, Budget::Blocks(400));
        for (k, &i) in pending.iter().enumerate() {
            if results[k].is_exact() || results[k].best().is_some() {
                done[i] = true;
            } else {
                waited[i] += 1;
            }
        }
    }
    assert!(
        done.iter().all(|d| *d),
        "every request is served eventually"
    );
    assert!(waited.iter().all(|&w| w < 100));
}
