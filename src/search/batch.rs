//! Many queries at once, inside a budget.
//!
//! A [`Searcher`] owns a dedicated rayon pool (so a game's own threads are left alone) and
//! one [`Scratch`] per worker, allocated up front: a batch allocates nothing. Requests are
//! served in priority order, forced ones first, then the longest waiting; tiles of
//! consecutive requests go to the workers, which share the index's upper levels in cache.
//! The budget is either work (blocks scored: deterministic on one thread; with several, which
//! search gets the last blocks depends on timing) or time; a request the budget
//! cuts short returns its best so far, marked not exact, and requests not reached are
//! `Deferred` to the next frame.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::db::Database;
use crate::error::{Error, Result};

use super::kernel::Kernel;
use super::query::{Query, SearchResult};
use super::scan::{Allowance, Scratch, Unlimited, search_with};

/// One request of a batch.
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    /// The query.
    pub query: Query<'a>,
    /// Must be served this frame (a path change, a clip ending).
    pub forced: bool,
    /// Frames this request has already been deferred.
    pub waited: u32,
}

/// Anything that can hand a batch its requests by index: a slice of [`Request`]s, or a
/// view over caller-owned query buffers (so a frame loop never builds a request list).
pub trait Requests: Sync {
    /// Number of requests.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Request `i` (`i < len()`).
    fn get(&self, i: usize) -> Request<'_>;
}

impl Requests for [Request<'_>] {
    fn len(&self) -> usize {
        <[Request]>::len(self)
    }
    fn get(&self, i: usize) -> Request<'_> {
        self[i]
    }
}

impl Requests for Vec<Request<'_>> {
    fn len(&self) -> usize {
        self.as_slice().len()
    }
    fn get(&self, i: usize) -> Request<'_> {
        self[i]
    }
}

/// How much a search or a batch may do (the one budget type of the search API).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// Everything, exactly.
    Unlimited,
    /// At most this many 16-frame blocks scored in all (the same results every run on one
    /// thread; with more, which searches get the last blocks depends on timing).
    Blocks(u64),
    /// Until this much time has passed.
    Time(Duration),
}

/// What a batch did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BatchStats {
    /// Requests searched to the end.
    pub exact: usize,
    /// Requests cut short by the budget (best so far returned).
    pub approximate: usize,
    /// Requests not reached.
    pub deferred: usize,
    /// Blocks scored.
    pub blocks: u64,
}

/// Requests per task.
const TILE: usize = 8;
/// Blocks a search reserves from a shared work budget at a time.
const GRANT: u64 = 16;

/// Runs batches of searches on a dedicated thread pool.
pub struct Searcher {
    pool: rayon::ThreadPool,
    kernel: Kernel,
    scratch: Vec<Mutex<Scratch>>,
    order: Mutex<Vec<u32>>,
    keys: Mutex<Vec<(u64, u32)>>,
    staged: Mutex<Vec<SearchResult>>,
}

impl std::fmt::Debug for Searcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Searcher")
            .field("threads", &self.pool.current_num_threads())
            .field("kernel", &self.kernel)
            .finish()
    }
}

impl Searcher {
    /// A searcher for databases of `dims` dimensions on `threads` worker threads, using the
    /// fastest kernel, preallocated for batches of up to `capacity` requests.
    pub fn new(threads: usize, dims: usize, capacity: usize) -> Result<Searcher> {
        Searcher::with_kernel(threads, dims, capacity, Kernel::best())
    }

    /// The same with a given kernel.
    pub fn with_kernel(
        threads: usize,
        dims: usize,
        capacity: usize,
        kernel: Kernel,
    ) -> Result<Searcher> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("footfall-search-{i}"))
            .build()
            .map_err(|e| Error::InvalidArgument(format!("cannot start the search pool: {e}")))?;
        Ok(Searcher {
            pool,
            kernel,
            scratch: (0..threads + 1)
                .map(|_| Mutex::new(Scratch::new(dims)))
                .collect(),
            order: Mutex::new(Vec::with_capacity(capacity)),
            keys: Mutex::new(Vec::with_capacity(capacity)),
            staged: Mutex::new(Vec::with_capacity(capacity)),
        })
    }

    /// Runs `f` inside the searcher's dedicated pool (for the per-character work of a frame,
    /// so the engine's own threads are never used).
    pub fn install<T: Send>(&self, f: impl FnOnce() -> T + Send) -> T {
        self.pool.install(f)
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// The kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Searches every request, writing `results[i]` for `requests[i]`.
    ///
    /// # Panics
    /// If `results` is shorter than `requests`.
    pub fn search_batch<R: Requests + ?Sized>(
        &self,
        db: &Database,
        requests: &R,
        results: &mut [SearchResult],
        budget: Budget,
    ) -> BatchStats {
        assert!(
            results.len() >= requests.len(),
            "one result slot per request"
        );
        let mut order = self.order.lock().expect("not poisoned");
        let mut staged = self.staged.lock().expect("not poisoned");
        // Forced first, then the longest waiting; within each, nearby queries together
        // (the index's locality key), then request order.
        let mut keys = self.keys.lock().expect("not poisoned");
        let index = db.index();
        keys.clear();
        keys.extend((0..requests.len() as u32).map(|i| {
            let r = requests.get(i as usize);
            let priority = (u64::from(!r.forced) << 63) | (u64::from(u32::MAX - r.waited) << 31);
            let near = u64::from(index.locality_key(r.query.features));
            (priority | near, i)
        }));
        keys.sort_unstable();
        order.clear();
        order.extend(keys.iter().map(|&(_, i)| i));
        staged.clear();
        staged.resize(requests.len(), SearchResult::Deferred);

        let work = AtomicU64::new(match budget {
            Budget::Blocks(b) => b,
            _ => u64::MAX,
        });
        let deadline = match budget {
            Budget::Time(t) => Some(Instant::now() + t),
            _ => None,
        };
        let blocks = AtomicU64::new(0);
        let kernel = self.kernel;
        let scratch = &self.scratch;
        // Forced requests run first, as a phase of their own, so they have the first claim
        // on the budget whatever the threads do; then the rest, longest waiting first.
        let forced = order
            .iter()
            .take_while(|&&i| requests.get(i as usize).forced)
            .count();
        let (ids_forced, ids_rest) = order.split_at(forced);
        let (out_forced, out_rest) = staged.split_at_mut(forced);
        // One tile of requests: searched one after another on one worker.
        let tile = |ids: &[u32], out: &mut [SearchResult], s: &mut Scratch| {
            for (&id, res) in ids.iter().zip(out.iter_mut()) {
                if deadline.is_some_and(|d| Instant::now() >= d)
                    || work.load(Ordering::Relaxed) == 0
                {
                    *res = SearchResult::Deferred;
                    continue;
                }
                *res = run_one(
                    db,
                    kernel,
                    &requests.get(id as usize).query,
                    s,
                    &work,
                    deadline,
                );
                blocks.fetch_add(s.blocks_scored, Ordering::Relaxed);
            }
        };
        for (ids, out) in [(ids_forced, out_forced), (ids_rest, out_rest)] {
            if ids.len() <= TILE {
                // Too little to share: waking the pool would cost more than the work
                // (tens of microseconds), so the calling thread does it.
                let mut s = scratch[scratch.len() - 1].lock().expect("not poisoned");
                tile(ids, out, &mut s);
                continue;
            }
            self.pool.install(|| {
                ids.par_chunks(TILE)
                    .zip(out.par_chunks_mut(TILE))
                    .for_each(|(ids, out)| {
                        let slot = rayon::current_thread_index().unwrap_or(scratch.len() - 1);
                        let mut s = scratch[slot.min(scratch.len() - 1)]
                            .lock()
                            .expect("not poisoned");
                        tile(ids, out, &mut s);
                    });
            });
        }
        let mut stats = BatchStats {
            blocks: blocks.load(Ordering::Relaxed),
            ..BatchStats::default()
        };
        for (k, &id) in order.iter().enumerate() {
            let r = staged[k];
            match r {
                SearchResult::Deferred => stats.deferred += 1,
                r if r.is_exact() || r == SearchResult::InvalidQuery => stats.exact += 1,
                _ => stats.approximate += 1,
            }
            results[id as usize] = r;
        }
        stats
    }
}

/// A search's share of the batch budget: grants of blocks reserved from the shared counter,
/// with the deadline checked at every grant.
struct Shared<'a> {
    local: u64,
    work: &'a AtomicU64,
    deadline: Option<Instant>,
}

impl Allowance for Shared<'_> {
    #[inline]
    fn next_block(&mut self) -> bool {
        if self.local == 0 {
            if self.deadline.is_some_and(|d| Instant::now() >= d) {
                return false;
            }
            self.local = reserve(self.work, GRANT);
            if self.local == 0 {
                return false;
            }
        }
        self.local -= 1;
        true
    }
}

fn run_one(
    db: &Database,
    kernel: Kernel,
    query: &Query,
    scratch: &mut Scratch,
    work: &AtomicU64,
    deadline: Option<Instant>,
) -> SearchResult {
    if work.load(Ordering::Relaxed) == u64::MAX && deadline.is_none() {
        return search_with(db, kernel, query, scratch, &mut Unlimited);
    }
    let mut share = Shared {
        local: 0,
        work,
        deadline,
    };
    let result = search_with(db, kernel, query, scratch, &mut share);
    if share.local > 0 && work.load(Ordering::Relaxed) != u64::MAX {
        work.fetch_add(share.local, Ordering::Relaxed);
    }
    result
}

fn reserve(work: &AtomicU64, want: u64) -> u64 {
    let mut cur = work.load(Ordering::Relaxed);
    loop {
        if cur == u64::MAX {
            return want;
        }
        let take = cur.min(want);
        if take == 0 {
            return 0;
        }
        match work.compare_exchange_weak(cur, cur - take, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return take,
            Err(now) => cur = now,
        }
    }
}
