//! One query: brute force (the reference) and the pruned, exact search.

use std::time::Instant;

use crate::db::Database;
use crate::db::format::BLOCK;

use super::batch::Budget;
use super::index::{BoxSet, FANOUT, LevelBoxes, SearchIndex, rotate};
use super::kernel::{ActiveDims, Kernel, Strides};
use super::query::{Match, Query, SearchResult};

/// Safety margin of the pruning test against float rounding: a node is skipped only when
/// its lower bound exceeds the best cost by this relative amount.
const PRUNE_MARGIN: f32 = 1e-4;

/// Leading dimensions of a block prefetched before it is scored.
const PREFETCH_DIMS: usize = 8;

/// Asks the CPU to start loading the cache lines of `v[range]` (clamped to `v`).
#[inline]
fn prefetch<T>(v: &[T], range: std::ops::Range<usize>) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let per_line = (64 / std::mem::size_of::<T>().max(1)).max(1);
        let end = range.end.min(v.len());
        for at in (range.start..end).step_by(per_line) {
            // SAFETY: SSE is part of every x86-64 CPU; a prefetch only hints the cache and
            // never faults (the address is inside `v` anyway).
            unsafe { _mm_prefetch::<_MM_HINT_T0>((&v[at] as *const T).cast()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (v, range);
}

/// Per-thread working memory of a search (allocated once, reused by every query).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    active: ActiveDims,
    /// `active` with the dimensions at their positions in the index's copy.
    indexed: ActiveDims,
    /// The query in principal-axis coordinates (unit multipliers), when the index's
    /// rotation applies.
    rotated: ActiveDims,
    /// Buffer of the rotated query's values.
    rotated_query: Vec<f32>,
    costs: [f32; BLOCK],
    /// Blocks scored by the last search.
    pub blocks_scored: u64,
    /// Nodes bounded by the last search.
    pub nodes_bounded: u64,
}

impl Scratch {
    /// Scratch sized for `dims` dimensions.
    pub fn new(dims: usize) -> Scratch {
        Scratch {
            active: ActiveDims::with_capacity(dims),
            indexed: ActiveDims::with_capacity(dims),
            rotated: ActiveDims::with_capacity(dims),
            rotated_query: Vec::with_capacity(dims),
            ..Scratch::default()
        }
    }
}

/// The best candidate so far.
#[derive(Debug, Clone, Copy)]
struct Best {
    cost: f32,
    frame: u32,
}

impl Best {
    /// Nothing found yet; only costs up to `max_cost` will be taken.
    fn within(max_cost: f32) -> Best {
        Best {
            cost: max_cost,
            frame: u32::MAX,
        }
    }

    #[inline]
    fn offer(&mut self, cost: f32, frame: u32) {
        if cost < self.cost || (cost == self.cost && frame < self.frame) {
            self.cost = cost;
            self.frame = frame;
        }
    }
}

struct Ctx<'a> {
    index: SearchIndex<'a>,
    slot_frame: &'a [u32],
    features: &'a [f32],
    strides: Strides,
    frames: u32,
    flags: &'a [u32],
    tags: &'a [u64],
    stop: &'a [f32],
    speed: &'a [f32],
    kernel: Kernel,
    query: &'a Query<'a>,
    /// The filter accepts every frame (node summaries need not be checked).
    trivial_filter: bool,
}

fn valid(db: &Database, q: &Query) -> bool {
    let dims = db.dims();
    q.features.len() == dims
        && q.multipliers.len() == dims
        && q.features.iter().all(|v| v.is_finite())
        && q.multipliers.iter().all(|m| m.is_finite() && *m >= 0.0)
        && q.transition_cost.is_finite()
        && q.transition_cost >= 0.0
        && !q.max_cost.is_nan()
        && q.current.is_none_or(|c| (c as usize) < db.frames())
}

impl<'a> Ctx<'a> {
    /// A search of the database's index (its features and filter channels in slot
    /// order), with `scratch.indexed` set for the query.
    fn new(db: &'a Database, kernel: Kernel, query: &'a Query<'a>) -> Ctx<'a> {
        let index = db.index();
        Ctx {
            index,
            slot_frame: index.slot_frame(),
            features: index.features(),
            strides: Strides {
                dim: BLOCK,
                block: BLOCK * index.dims(),
            },
            frames: db.frames() as u32,
            flags: index.flags(),
            tags: index.tags(),
            stop: index.stop(),
            speed: index.speed(),
            kernel,
            query,
            trivial_filter: *query.filter == super::query::Filter::default(),
        }
    }

    /// Whether the filter accepts the frame in `slot`.
    #[inline]
    fn accepts(&self, slot: usize, frame: u32) -> bool {
        self.query.filter.accepts(
            frame,
            self.flags[slot],
            self.tags[slot],
            self.stop[slot],
            self.speed[slot],
        )
    }

    /// Seeds the best with the current frame, if the filter accepts it (scored in its
    /// block with the same kernel as every other frame, so its cost is bit-identical).
    fn seed(&self, scratch: &mut Scratch) -> Best {
        let mut best = Best::within(self.query.max_cost);
        if let Some(c) = self.query.current {
            let slot = self
                .index
                .frame_slot()
                .get(c as usize)
                .map_or(usize::MAX, |&s| s as usize);
            if slot < self.slot_frame.len() && self.accepts(slot, c) {
                self.kernel.block_costs(
                    self.features,
                    self.strides,
                    slot / BLOCK,
                    &scratch.indexed,
                    f32::INFINITY,
                    &mut scratch.costs,
                );
                best.offer(scratch.costs[slot % BLOCK], c);
            }
        }
        best
    }

    /// Asks the CPU to start loading a block's leading dimensions (the ones scored first,
    /// before the early exit usually stops), so the load overlaps the current block's work.
    #[inline]
    fn prefetch_block(&self, block: usize) {
        let start = block * self.strides.block;
        prefetch(
            self.features,
            start..start + self.strides.block.min(PREFETCH_DIMS * BLOCK),
        );
    }

    /// Scores one block and offers its frames.
    #[inline]
    fn scan_block(&self, block: usize, best: &mut Best, scratch: &mut Scratch) {
        scratch.blocks_scored += 1;
        // A frame is offered when `cost + bias` may tie or beat the best (the exact
        // comparison happens in `offer`).
        let bound = room(best.cost, self.query.transition_cost) * (1.0 + 1e-6) + f32::MIN_POSITIVE;
        if !self.kernel.block_costs(
            self.features,
            self.strides,
            block,
            &scratch.indexed,
            bound,
            &mut scratch.costs,
        ) {
            return;
        }
        let first = block * BLOCK;
        for (i, &c) in scratch.costs.iter().enumerate() {
            let slot = first + i;
            let f = self.slot_frame[slot];
            if f >= self.frames || c > bound || Some(f) == self.query.current {
                continue;
            }
            if self.accepts(slot, f) {
                best.offer(c + self.query.transition_cost, f);
            }
        }
    }

    fn result(&self, best: Best, exact: bool) -> SearchResult {
        if best.frame == u32::MAX {
            SearchResult::NoMatch { exact }
        } else {
            SearchResult::Found {
                best: Match {
                    frame: best.frame,
                    cost: best.cost,
                },
                exact,
            }
        }
    }
}

/// The reference: scores every frame (with the kernel's early exit, in the index's slot
/// order) and applies the filter frame by frame.
pub fn brute_force(
    db: &Database,
    kernel: Kernel,
    query: &Query,
    scratch: &mut Scratch,
) -> SearchResult {
    if !valid(db, query) {
        return SearchResult::InvalidQuery;
    }
    scratch
        .active
        .set(query.features, query.multipliers, db.dim_spread());
    scratch.blocks_scored = 0;
    scratch.nodes_bounded = 0;
    let ctx = Ctx::new(db, kernel, query);
    scratch
        .indexed
        .remap(&scratch.active, ctx.index.dim_position());
    let mut best = ctx.seed(scratch);
    for block in 0..db.padded_frames() / BLOCK {
        ctx.scan_block(block, &mut best, scratch);
    }
    ctx.result(best, true)
}

/// Lower bounds of nodes `range` of `level` (whole groups of 16 siblings, at most 64
/// nodes) into `out`; a group whose every bound exceeds `limit` is left at +∞ (pruned).
#[inline]
fn bound_nodes(
    kernel: Kernel,
    level: &LevelBoxes,
    range: std::ops::Range<usize>,
    active: &ActiveDims,
    limit: f32,
    out: &mut [f32],
) {
    let first_group = range.start / FANOUT;
    let mut lanes = [0.0f32; FANOUT];
    for (g, out) in out[..range.len()].chunks_mut(FANOUT).enumerate() {
        let base = (first_group + g) * level.dims * FANOUT;
        if kernel.box_bounds(level.lo, level.hi, base, active, limit, &mut lanes) {
            out.copy_from_slice(&lanes[..out.len()]);
        } else {
            out.fill(f32::INFINITY);
        }
    }
}

/// How much work a search may still do: asked before every block it scores.
pub(crate) trait Allowance {
    /// Whether one more block may be scored.
    fn next_block(&mut self) -> bool;
}

/// No limit: the search always completes.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Unlimited;

impl Allowance for Unlimited {
    #[inline]
    fn next_block(&mut self) -> bool {
        true
    }
}

/// At most this many blocks.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Blocks(pub u64);

impl Allowance for Blocks {
    #[inline]
    fn next_block(&mut self) -> bool {
        if self.0 == 0 {
            return false;
        }
        self.0 -= 1;
        true
    }
}

/// Until a deadline, checked every [`DEADLINE_CHECK`] blocks.
struct Deadline {
    at: Instant,
    left: u32,
}

/// Blocks scored between two looks at the clock of a time budget.
const DEADLINE_CHECK: u32 = 16;

impl Allowance for Deadline {
    #[inline]
    fn next_block(&mut self) -> bool {
        if self.left == 0 {
            if Instant::now() >= self.at {
                return false;
            }
            self.left = DEADLINE_CHECK;
        }
        self.left -= 1;
        true
    }
}

/// The pruned, exact search: best-first descent of the index, skipping every node whose
/// box is farther than the best cost so far or whose frames the filter rules out. Returns
/// the same frame and cost as [`brute_force`] with the same kernel. If the budget runs out
/// first, the result is the best found so far, marked not exact.
pub fn search(
    db: &Database,
    kernel: Kernel,
    query: &Query,
    scratch: &mut Scratch,
    budget: Budget,
) -> SearchResult {
    match budget {
        Budget::Unlimited => search_with(db, kernel, query, scratch, &mut Unlimited),
        Budget::Blocks(n) => search_with(db, kernel, query, scratch, &mut Blocks(n)),
        Budget::Time(t) => {
            let mut deadline = Deadline {
                at: Instant::now() + t,
                left: 0,
            };
            search_with(db, kernel, query, scratch, &mut deadline)
        }
    }
}

/// [`search`] within any allowance (a batch's share of its budget).
pub(crate) fn search_with(
    db: &Database,
    kernel: Kernel,
    query: &Query,
    scratch: &mut Scratch,
    allowance: &mut impl Allowance,
) -> SearchResult {
    if !valid(db, query) {
        return SearchResult::InvalidQuery;
    }
    scratch
        .active
        .set(query.features, query.multipliers, db.dim_spread());
    scratch.blocks_scored = 0;
    scratch.nodes_bounded = 0;
    let ctx = Ctx::new(db, kernel, query);
    let index = ctx.index;
    // Bound with principal-axis boxes when the query uses the multipliers they are for.
    let pca = index.pca().filter(|p| p.multipliers == query.multipliers);
    scratch.indexed.remap(&scratch.active, index.dim_position());
    if let Some(p) = pca {
        let k = p.k();
        scratch.rotated_query.resize(k, 0.0);
        rotate(
            p.rotation,
            k,
            |j| query.features[p.dims[j] as usize],
            &mut scratch.rotated_query,
        );
        scratch.rotated.set_unit(&scratch.rotated_query);
    }
    let mut best = ctx.seed(scratch);
    let top = index.levels() - 1;
    let bounds = match pca {
        Some(p) => Bounds {
            set: p.boxes_for(query.filter),
            rotated: true,
            slack: p.rounding_slack(query.features),
        },
        None => Bounds {
            set: BoxSet::Original,
            rotated: false,
            slack: 0.0,
        },
    };
    let exact = descend(
        &bounds,
        &ctx,
        top,
        0..index.nodes(top),
        &mut best,
        scratch,
        allowance,
    );
    ctx.result(best, exact)
}

/// How large a frame's cost may be for `cost + bias` to tie or beat `best` once rounded:
/// `best − bias`, plus the rounding of the sum (a cost far below the bias can still tie).
#[inline]
fn room(best: f32, bias: f32) -> f32 {
    if best.is_infinite() {
        return best;
    }
    best - bias + 2.0 * best.abs() * f32::EPSILON
}

/// Which boxes bound the nodes: the original ones, or the principal-axis ones.
struct Bounds {
    set: BoxSet,
    rotated: bool,
    /// How far rounding may have moved the query and the frames in the boxes' coordinates
    /// (Euclidean, a bound): 0 for the original coordinates, where a box's bound and its
    /// frames' costs come from the same values and arithmetic.
    slack: f32,
}

impl Bounds {
    /// The largest box bound that may hold a frame tying or beating `best`: the room left
    /// by the bias, the relative margin, and the rounding slack (a bound `b` holds frames
    /// at distance at least `(√b − slack)²`).
    #[inline]
    fn limit(&self, best: f32, bias: f32) -> f32 {
        let room = room(best, bias);
        if room < 0.0 {
            return -1.0;
        }
        let r = room / (1.0 - PRUNE_MARGIN);
        let l = if self.slack > 0.0 {
            let s = r.sqrt() + self.slack;
            s * s
        } else {
            r
        };
        l * (1.0 + 1e-6)
    }
}

/// Visits nodes `range` of `level` best-first (nearest box first, depth first), skipping
/// every node whose bound exceeds [`Bounds::limit`] or whose frames the filter rules out.
/// Returns false when the allowance ran out.
#[allow(clippy::too_many_arguments)]
fn descend(
    bounds: &Bounds,
    ctx: &Ctx,
    level: usize,
    range: std::ops::Range<usize>,
    best: &mut Best,
    scratch: &mut Scratch,
    allowance: &mut impl Allowance,
) -> bool {
    const MAX: usize = 64;
    debug_assert!(range.len() <= MAX);
    let summaries = ctx.index.summaries(level);
    let bx = ctx.index.boxes(bounds.set, level);
    let mut lb = [0.0f32; MAX];
    let active = if bounds.rotated {
        &scratch.rotated
    } else {
        &scratch.indexed
    };
    let bias = ctx.query.transition_cost;
    // Nodes with a bound above this cannot hold a frame that ties or beats the best.
    let limit = bounds.limit(best.cost, bias);
    bound_nodes(ctx.kernel, &bx, range.clone(), active, limit, &mut lb);
    scratch.nodes_bounded += range.len() as u64;
    // Candidates: nodes whose bound may beat the best so far and whose frames the filter
    // may accept; visited nearest first.
    // Sort keys: the bound's bits (non-negative floats order like their bits), then the
    // node, so the order is total and the sort a plain integer sort.
    let mut order = [0u64; MAX];
    let mut n = 0;
    for (i, &bound) in lb.iter().enumerate().take(range.len()) {
        if bound <= limit
            && if ctx.trivial_filter {
                // Only nodes without frames (empty boxes) are infinitely far, unless the
                // query's values overflow the bound; then the summary decides.
                bound < f32::INFINITY || summaries[range.start + i].frames > 0
            } else {
                summaries[range.start + i].may_pass(ctx.query.filter)
            }
        {
            order[n] = (u64::from(bound.to_bits()) << 8) | i as u64;
            n += 1;
        }
    }
    let order = &mut order[..n];
    order.sort_unstable();
    let child = |key: u64| (key & 0xff) as usize;
    if level == 0 && !order.is_empty() {
        ctx.prefetch_block(range.start + child(order[0]));
    }
    for (j, &key) in order.iter().enumerate() {
        let i = child(key);
        if lb[i] > bounds.limit(best.cost, bias) {
            break;
        }
        let node = range.start + i;
        if level == 0 {
            if let Some(&next) = order.get(j + 1) {
                ctx.prefetch_block(range.start + child(next));
            }
            if !allowance.next_block() {
                return false;
            }
            ctx.scan_block(node, best, scratch);
        } else {
            if let Some(&next) = order.get(j + 1) {
                // The next candidate's children: the start of their boxes' streams.
                let bx = ctx.index.boxes(bounds.set, level - 1);
                let at = (range.start + child(next)) * bx.dims * FANOUT;
                let lead = PREFETCH_DIMS * FANOUT;
                prefetch(bx.lo, at..at + lead);
                prefetch(bx.hi, at..at + lead);
            }
            let below = ctx.index.nodes(level - 1);
            let kids = node * FANOUT..((node + 1) * FANOUT).min(below);
            if !descend(bounds, ctx, level - 1, kids, best, scratch, allowance) {
                return false;
            }
        }
    }
    true
}
