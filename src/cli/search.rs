//! `footfall search` and `footfall bench-search`.

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use footfall::db::Database;
use footfall::search::sample::real_queries;
use footfall::search::{
    Budget, Filter, Kernel, Layout, Query, Request, Scratch, SearchResult, Searcher, brute_force,
    search,
};
use footfall::{Error, Result};

/// Reads a `.npy` file of float32 in C order with shape (rows, cols).
pub fn read_npy(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |what: &str| Error::InvalidArgument(format!("{}: {what}", path.display()));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file"));
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Err(bad("unsupported .npy version")),
    };
    let header = bytes
        .get(start..start + hlen)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated header"))?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        return Err(bad("expected float32 ('<f4') in C order"));
    }
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let dims: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("bad shape")))
        .collect::<Result<_>>()?;
    let (rows, cols) = match dims.as_slice() {
        [r, c] => (*r, *c),
        [c] => (1, *c),
        _ => return Err(bad("expected a 2-D array")),
    };
    let data = &bytes[start + hlen..];
    let expected = rows.checked_mul(cols).and_then(|n| n.checked_mul(4));
    if expected != Some(data.len()) {
        return Err(bad(&format!(
            "expected {rows} × {cols} values, found {} bytes",
            data.len()
        )));
    }
    let values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok((rows, cols, values))
}

fn kernel_by_name(name: Option<&str>) -> Result<Kernel> {
    match name {
        None => Ok(Kernel::best()),
        Some(n) => Kernel::ALL
            .into_iter()
            .find(|k| k.name() == n || k.name().starts_with(n))
            .filter(|k| k.is_available())
            .ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "kernel `{n}` is not available here (available: {})",
                    Kernel::available()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            }),
    }
}

/// How `footfall search` searches and reports.
pub struct SearchOptions<'a> {
    /// The brute-force reference instead of the pruned search.
    pub brute: bool,
    /// Only frames where a transition is allowed.
    pub transitions: bool,
    /// Kernel name (default: the fastest available).
    pub kernel: Option<&'a str>,
    /// Verify the database's checksums first.
    pub verify: bool,
    /// Print JSON instead of text.
    pub json: bool,
}

pub fn search_file(db_path: &Path, queries: &Path, out: &Path, o: SearchOptions) -> Result<()> {
    let SearchOptions {
        brute,
        transitions,
        kernel,
        verify,
        json,
    } = o;
    footfall::offline::refuse_overwriting_input(out, &[db_path, queries])?;
    let db = Database::open(db_path)?;
    if verify {
        db.verify()?;
    }
    let (rows, cols, values) = read_npy(queries)?;
    if cols != db.dims() {
        return Err(Error::InvalidArgument(format!(
            "{}: queries have {cols} columns, the database {} dimensions",
            queries.display(),
            db.dims()
        )));
    }
    // A query that is not finite has no answer: an error naming it, not a row to guess at.
    if let Some(at) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "{}: query {} column {} is {} (every value must be finite)",
            queries.display(),
            at / cols.max(1),
            at % cols.max(1),
            values[at]
        )));
    }
    let kernel = kernel_by_name(kernel)?;
    let m = db.schema().default_multipliers();
    let filter = if transitions {
        Filter::transitions()
    } else {
        Filter::default()
    };
    let mut scratch = Scratch::new(db.dims());
    let mut csv = String::from("query,frame,cost,exact\n");
    let started = Instant::now();
    for (i, q) in values.chunks_exact(cols).enumerate().take(rows) {
        let query = Query::new(q, &m, &filter);
        let r = if brute {
            brute_force(&db, kernel, &query, &mut scratch)
        } else {
            search(&db, kernel, &query, &mut scratch, Budget::Unlimited)
        };
        match r {
            SearchResult::Found { best, exact } => {
                let _ = writeln!(csv, "{i},{},{},{exact}", best.frame, best.cost);
            }
            SearchResult::NoMatch { exact } => {
                let _ = writeln!(csv, "{i},,,{exact}");
            }
            other => {
                let _ = writeln!(csv, "{i},,,false # {other:?}");
            }
        }
    }
    let elapsed = started.elapsed();
    footfall::offline::write_atomically(out, csv.as_bytes())?;
    if json {
        return super::print_json(&serde_json::json!({
            "queries": rows,
            "search": if brute { "brute force" } else { "pruned" },
            "kernel": kernel.name(),
            "seconds": elapsed.as_secs_f64(),
            "microseconds_per_query": elapsed.as_secs_f64() / rows.max(1) as f64 * 1e6,
            "out": out.display().to_string(),
        }));
    }
    say!(
        "{} ({}, kernel {}) in {:.3} s ({:.1} µs each); results in {}",
        super::count(rows, "query").replace("querys", "queries"),
        if brute { "brute force" } else { "pruned" },
        kernel.name(),
        elapsed.as_secs_f64(),
        elapsed.as_secs_f64() / rows.max(1) as f64 * 1e6,
        out.display()
    );
    Ok(())
}

fn time_per_query(mut f: impl FnMut(usize), n: usize) -> f64 {
    let t = Instant::now();
    for i in 0..n {
        f(i);
    }
    t.elapsed().as_secs_f64() / n as f64 * 1e6
}

pub fn bench(db_path: &Path) -> Result<()> {
    let opened = Instant::now();
    let db = Database::open(db_path)?;
    let open_ms = opened.elapsed().as_secs_f64() * 1e3;
    let index = db.index();
    let built = Instant::now();
    let temporal = db.with_index(Layout::Temporal)?;
    let build_ms = built.elapsed().as_secs_f64() * 1e3;
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let queries = real_queries(&db, 1000, 0.05, 7, |_| true);
    let mut s = Scratch::new(db.dims());
    let q = |i: usize| Query::new(&queries[i % queries.len()], &m, &filter);
    let kernel = Kernel::best();
    say!(
        "{}: {} frames, {} dims; opened in {open_ms:.2} ms with its {:?} index baked in ({:.1} MB); \
         the temporal baseline's index built in {build_ms:.0} ms",
        db_path.display(),
        db.frames(),
        db.dims(),
        index.layout(),
        index.bytes() as f64 / 1e6
    );
    say!("single query (real queries: database frames with noise ±0.05), µs per query:");
    let n_brute = (2_000_000 / db.frames()).clamp(20, 300);
    let scalar = time_per_query(
        |i| {
            std::hint::black_box(brute_force(&db, Kernel::Scalar, &q(i), &mut s));
        },
        n_brute,
    );
    let simd = time_per_query(
        |i| {
            std::hint::black_box(brute_force(&db, kernel, &q(i), &mut s));
        },
        n_brute,
    );
    let pruned_t = time_per_query(
        |i| {
            std::hint::black_box(search(&temporal, kernel, &q(i), &mut s, Budget::Unlimited));
        },
        1000,
    );
    let pruned = time_per_query(
        |i| {
            std::hint::black_box(search(&db, kernel, &q(i), &mut s, Budget::Unlimited));
        },
        1000,
    );
    say!("  brute force, scalar             {scalar:10.1}");
    say!(
        "  brute force, {:18} {simd:10.1}   ({:.1}× scalar)",
        kernel.name(),
        scalar / simd
    );
    say!(
        "  pruned, temporal blocks          {pruned_t:10.1}   ({:.1}× SIMD brute force)",
        simd / pruned_t
    );
    say!(
        "  pruned, KD-tree blocks           {pruned:10.1}   ({:.1}× SIMD brute force)",
        simd / pruned
    );
    say!("batch throughput (queries per second):");
    for threads in [1, 2] {
        let searcher = Searcher::new(threads, db.dims(), 1000)?;
        for n in [1usize, 100, 1000] {
            let requests: Vec<Request> = (0..n)
                .map(|i| Request {
                    query: q(i),
                    forced: false,
                    waited: 0,
                })
                .collect();
            let mut results = vec![SearchResult::Deferred; n];
            let reps = (3000 / n).max(3);
            let t = Instant::now();
            for _ in 0..reps {
                searcher.search_batch(&db, &requests, &mut results, Budget::Unlimited);
            }
            let per = t.elapsed().as_secs_f64() / reps as f64;
            say!(
                "  {threads} thread(s), {n:4} queries: {:10.0} q/s  ({:.3} ms per batch)",
                n as f64 / per,
                per * 1e3
            );
        }
    }
    // The same from frames the filter admits: a character searches while a foot is
    // planted, so its own pose passes; queries from other frames look for their nearest
    // admitted frame farther away and visit several times more blocks.
    let admitted = real_queries(&db, 1000, 0.05, 7, |f| filter.admits(&db, f));
    if admitted.len() == 1000 {
        let requests: Vec<Request> = admitted
            .iter()
            .map(|features| Request {
                query: Query { features, ..q(0) },
                forced: false,
                waited: 0,
            })
            .collect();
        let mut results = vec![SearchResult::Deferred; 1000];
        for threads in [1, 2] {
            let searcher = Searcher::new(threads, db.dims(), 1000)?;
            let t = Instant::now();
            for _ in 0..3 {
                searcher.search_batch(&db, &requests, &mut results, Budget::Unlimited);
            }
            let per = t.elapsed().as_secs_f64() / 3.0;
            say!(
                "  {threads} thread(s), 1000 queries from admitted frames: {:10.0} q/s  ({:.3} ms per batch)",
                1000.0 / per,
                per * 1e3
            );
        }
    }
    let searcher = Searcher::new(2, db.dims(), 1000)?;
    let requests: Vec<Request> = (0..1000)
        .map(|i| Request {
            query: q(i),
            forced: i % 10 == 0,
            waited: (i % 7) as u32,
        })
        .collect();
    let mut results = vec![SearchResult::Deferred; 1000];
    let budget = Duration::from_millis(1);
    let mut overruns: Vec<f64> = Vec::new();
    let mut served = 0usize;
    for _ in 0..200 {
        let t = Instant::now();
        let stats = searcher.search_batch(&db, &requests, &mut results, Budget::Time(budget));
        overruns.push((t.elapsed().as_secs_f64() - budget.as_secs_f64()) * 1e6);
        served += stats.exact;
    }
    overruns.sort_by(f64::total_cmp);
    say!(
        "budget 1 ms, 1000 requests on 2 threads: {:.0} served exactly per batch on average; overrun p50 {:.0} µs, p99 {:.0} µs",
        served as f64 / 200.0,
        overruns[100],
        overruns[198]
    );
    Ok(())
}
