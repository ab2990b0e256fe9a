//! The search index: a hierarchy of boxes over 16-frame blocks.
//!
//! Level 0 holds, for every block, the minimum and maximum of every feature dimension; each
//! level above groups 16 nodes of the level below, until a level has at most 64 nodes. Every
//! node also summarises the filter channels of its frames (flags and tags that some or all
//! frames have, the range of stop distances and speeds), so whole nodes are skipped by the
//! filter as well as by their distance bound. Boxes are kept in half precision, rounded
//! outwards.
//!
//! With the default KD-tree layout ([`Layout::KdTree`]) the blocks are the leaves of a
//! KD-tree split in principal-component coordinates of the enabled dimensions, on multiples
//! of the node capacity so that every node is one subtree; boxes in those coordinates bound
//! every query that uses the schema's default multipliers ([`Pca`]), with extra sets over
//! only the frames the usual filters admit ([`BoxSet`]); other multipliers use the boxes in
//! the original coordinates. [`Layout::Temporal`] keeps the database's own order (blocks of
//! consecutive frames), as a baseline.
//!
//! Boxes are stored in groups of 16 siblings, dimension by dimension within a group, so the
//! lower bounds of a node's 16 children are computed from one contiguous run of memory, 16
//! lanes at a time. The index keeps its own copy of the features in block order for the same
//! reason. Building the index sorts the frames once (O(frames · log frames)); it happens once
//! per database, not per search.

use half::f16;

use crate::db::Database;
use crate::db::format::BLOCK;

use super::kernel::ActiveDims;
use super::query::Filter;

/// Children per node.
pub const FANOUT: usize = 16;

/// What a node's frames have, for the filter: whole nodes whose frames no filter could
/// accept are skipped without their bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Tags some frame has.
    pub tags_any: u64,
    /// Tags every frame has.
    pub tags_all: u64,
    /// Real frames in the node (0 for padding).
    pub frames: u32,
    /// Flags some frame has.
    pub flags_any: u32,
    /// Flags every frame has.
    pub flags_all: u32,
    /// Smallest stop distance.
    pub stop_min: f32,
    /// Largest stop distance.
    pub stop_max: f32,
    /// Smallest speed.
    pub speed_min: f32,
    /// Largest speed.
    pub speed_max: f32,
    /// Smallest frame index.
    pub first: u32,
    /// One past the largest frame index.
    pub end: u32,
}

impl Summary {
    /// A node without frames (the identity of [`Summary::merge`]).
    pub const EMPTY: Summary = Summary {
        tags_any: 0,
        tags_all: u64::MAX,
        frames: 0,
        flags_any: 0,
        flags_all: u32::MAX,
        stop_min: f32::INFINITY,
        stop_max: f32::NEG_INFINITY,
        speed_min: f32::INFINITY,
        speed_max: f32::NEG_INFINITY,
        first: u32::MAX,
        end: 0,
    };

    /// One frame's summary.
    pub fn frame(frame: u32, flags: u32, tags: u64, stop: f32, speed: f32) -> Summary {
        Summary {
            tags_any: tags,
            tags_all: tags,
            frames: 1,
            flags_any: flags,
            flags_all: flags,
            stop_min: stop,
            stop_max: stop,
            speed_min: speed,
            speed_max: speed,
            first: frame,
            end: frame + 1,
        }
    }

    /// The summary of both nodes' frames.
    pub fn merge(self, o: Summary) -> Summary {
        Summary {
            tags_any: self.tags_any | o.tags_any,
            tags_all: self.tags_all & o.tags_all,
            frames: self.frames + o.frames,
            flags_any: self.flags_any | o.flags_any,
            flags_all: self.flags_all & o.flags_all,
            stop_min: self.stop_min.min(o.stop_min),
            stop_max: self.stop_max.max(o.stop_max),
            speed_min: self.speed_min.min(o.speed_min),
            speed_max: self.speed_max.max(o.speed_max),
            first: self.first.min(o.first),
            end: self.end.max(o.end),
        }
    }

    /// Whether the filter could accept some frame of the node (conservative: `true` unless
    /// no frame can pass; `false` for a node without frames).
    #[inline]
    pub fn may_pass(&self, f: &Filter) -> bool {
        self.frames > 0
            && self.flags_any & f.require_flags == f.require_flags
            && self.flags_all & f.forbid_flags == 0
            && self.tags_any & f.require_tags == f.require_tags
            && (f.any_tags == 0 || self.tags_any & f.any_tags != 0)
            && self.tags_all & f.forbid_tags == 0
            && self.stop_max >= f.stop_distance.start
            && (self.stop_min < f.stop_distance.end
                || (f.stop_distance.end == f32::INFINITY && self.stop_min == f32::INFINITY))
            && self.speed_max >= f.speed.start
            && self.speed_min < f.speed.end
            && !f
                .exclude
                .iter()
                .any(|r| r.start <= self.first && self.end <= r.end && r.start < r.end)
    }
}

/// One level of the hierarchy.
#[derive(Debug, Clone, Default)]
pub struct Level {
    /// Nodes on this level.
    pub nodes: usize,
    /// Box minimum, in groups of 16 siblings: node `n`'s dimension at position `p` is at
    /// [`Level::at`]`(p, n)`, so the 16 children of one parent share one contiguous run
    /// (positions as in [`SearchIndex::dim_order`], or principal axes for [`Pca`] boxes).
    /// A node without frames has an empty box (`lo = +∞`, `hi = −∞`). Half precision,
    /// rounded down from the frames' minimum (half the memory, so a search streams half
    /// the bytes; the box only grows, so its bound stays a lower bound).
    pub lo: Vec<f16>,
    /// Box maximum, laid out like `lo`, rounded up.
    pub hi: Vec<f16>,
    /// Filter summary per node.
    pub summary: Vec<Summary>,
}

impl Level {
    /// Position of node `n`'s dimension `d` in `lo` and `hi`.
    #[inline]
    pub fn at(&self, d: usize, n: usize, dims: usize) -> usize {
        ((n / FANOUT) * dims + d) * FANOUT + n % FANOUT
    }

    /// Whether the filter could accept some frame of node `n`.
    #[inline]
    pub fn may_pass(&self, n: usize, f: &Filter) -> bool {
        self.summary[n].may_pass(f)
    }
}

/// How frames are grouped into blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Blocks of 16 consecutive frames (the database's own order and index).
    Temporal,
    /// Blocks are the leaves of a KD-tree: frames ordered by recursive splits on the axis
    /// of largest spread, so every block holds 16 similar frames from anywhere in the
    /// database, and every node above is one subtree (a reordered copy of the features is
    /// kept).
    KdTree,
}

/// Boxes in principal-component coordinates, for queries with the schema's default
/// multipliers (every enabled dimension weighted 1).
///
/// Rotating the enabled dimensions onto their principal axes changes no distance (the
/// rotation is orthonormal), but the database's frames lie close to a few of those axes, so
/// boxes in the rotated space are far tighter and prune far more. Leaves are still scored
/// in the original space, so costs are exactly brute force's.
#[derive(Debug, Clone)]
pub struct Pca {
    /// The enabled dimensions, in order.
    pub dims: Vec<u32>,
    /// Rotation, `k × k` column-major: entry `(i, j)` at `j·k + i` is the weight of enabled
    /// dimension `j` in principal axis `i` (largest variance first), so rotating a query
    /// is `k` vectorised column updates.
    pub rotation: Vec<f32>,
    /// The multipliers the rotation is valid for (1 on `dims`, 0 elsewhere).
    pub multipliers: Vec<f32>,
    /// Boxes per level (only `lo` and `hi` are filled), in the rotated coordinates, with
    /// the same nodes as [`SearchIndex::levels`].
    pub levels: Vec<Level>,
    /// The same boxes over only the frames that meet a flag condition (see
    /// [`Pca::levels_for`]).
    pub conditioned: Vec<BoxSet>,
    /// The largest Euclidean norm of a frame's enabled dimensions (for
    /// [`Pca::rounding_slack`]).
    pub max_norm: f32,
}

impl Pca {
    /// Number of rotated dimensions.
    pub fn k(&self) -> usize {
        self.dims.len()
    }

    /// How far, at most, rounding moves a query and the frames in rotated coordinates
    /// (Euclidean): [`rotate`] sums `k` products in order, so each coordinate is off by at
    /// most `k·ε·Σ|r·x| ≤ k·ε·|x|` (the rows have unit norm), `√k` times that over all
    /// axes, for the query and for the farthest frame. A box bound `b` then still bounds
    /// every frame in the box below by `(√b − slack)²`.
    pub fn rounding_slack(&self, query: &[f32]) -> f32 {
        let k = self.k() as f32;
        let norm = self
            .dims
            .iter()
            .map(|&d| query.get(d as usize).map_or(0.0, |v| v * v))
            .sum::<f32>()
            .sqrt();
        // 1.01: the rows' norms and the sums' own rounding, with room to spare.
        k.sqrt() * k * f32::EPSILON * 1.01 * (norm * 1.01 + self.max_norm)
    }

    /// The tightest boxes valid for a filter: those of the most specific condition every
    /// frame the filter accepts meets (a node's box then leaves out frames the filter
    /// rejects anyway), or the boxes over all frames.
    pub fn levels_for(&self, filter: &Filter) -> &[Level] {
        self.conditioned
            .iter()
            .filter(|b| b.condition.implied_by(filter))
            .max_by_key(|b| (b.condition.require | b.condition.forbid).count_ones())
            .map_or(&self.levels, |b| &b.levels)
    }
}

/// A condition on frame flags: every `require` bit set, no `forbid` bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlagCondition {
    /// Bits a frame must have.
    pub require: u32,
    /// Bits a frame must not have.
    pub forbid: u32,
}

impl FlagCondition {
    /// Whether a frame with these flags meets the condition.
    pub fn admits(&self, flags: u32) -> bool {
        flags & self.require == self.require && flags & self.forbid == 0
    }

    /// Whether every frame the filter accepts meets the condition.
    pub fn implied_by(&self, f: &Filter) -> bool {
        f.require_flags & self.require == self.require
            && f.forbid_flags & self.forbid == self.forbid
    }
}

/// Boxes over only the frames that meet a condition (a node with none has empty boxes,
/// `lo = +∞`, `hi = −∞`, whose bound is +∞).
#[derive(Debug, Clone)]
pub struct BoxSet {
    /// Which frames the boxes hold.
    pub condition: FlagCondition,
    /// Boxes per level, like [`Pca::levels`].
    pub levels: Vec<Level>,
}

/// Frames that fail a condition are left out of its boxes at least this often (in frames
/// per frame of the database) for the condition to get boxes of its own.
const MIN_SHARE: usize = 50;

/// The conditions the standard motion-matching filters imply, for which the index keeps
/// boxes: transitions allowed (a foot planted, not in an end zone), and that with exactly
/// one planted set of legs, for every set at least one frame in [`MIN_SHARE`] has.
fn conditions(db: &Database) -> Vec<FlagCondition> {
    use crate::db::format::frame_flags::{END_ZONE, PLANTED_SHIFT, TRANSITION_ALLOWED};
    let transitions = FlagCondition {
        require: TRANSITION_ALLOWED,
        forbid: END_ZONE,
    };
    let flags = &db.frame_flags()[..db.frames()];
    let legs = flags
        .iter()
        .fold(0u32, |a, &f| a | (f >> PLANTED_SHIFT) & 0xff);
    let mut count = std::collections::BTreeMap::<u32, usize>::new();
    for &f in flags.iter().filter(|&&f| transitions.admits(f)) {
        *count.entry((f >> PLANTED_SHIFT) & legs).or_default() += 1;
    }
    let mut out = Vec::new();
    if flags.iter().any(|&f| !transitions.admits(f)) {
        out.push(transitions);
    }
    for (&set, &n) in &count {
        if set != 0 && n * MIN_SHARE >= flags.len() {
            out.push(FlagCondition {
                require: TRANSITION_ALLOWED | set << PLANTED_SHIFT,
                forbid: END_ZONE | (legs & !set) << PLANTED_SHIFT,
            });
        }
    }
    out
}

/// Eigenvectors (rows, by descending eigenvalue) of a symmetric `k × k` matrix, by cyclic
/// Jacobi rotations.
fn symmetric_eigenvectors(mut a: Vec<f64>, k: usize) -> Vec<f64> {
    let mut v = vec![0.0f64; k * k];
    for i in 0..k {
        v[i * k + i] = 1.0;
    }
    // A matrix that is not finite (features of a damaged database: the runtime refuses such
    // a database, but the index may be built first) has no axes: keep the identity rather
    // than run every sweep on NaN.
    if a.iter().any(|x| !x.is_finite()) {
        return v;
    }
    let trace: f64 = (0..k).map(|i| a[i * k + i].abs()).sum::<f64>().max(1e-300);
    for _ in 0..64 {
        let off: f64 = (0..k)
            .flat_map(|p| (p + 1..k).map(move |q| (p, q)))
            .map(|(p, q)| a[p * k + q] * a[p * k + q])
            .sum();
        if off < 1e-24 * trace * trace {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[p * k + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * k + q] - a[p * k + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for r in 0..k {
                    let (arp, arq) = (a[r * k + p], a[r * k + q]);
                    a[r * k + p] = c * arp - s * arq;
                    a[r * k + q] = s * arp + c * arq;
                }
                for r in 0..k {
                    let (apr, aqr) = (a[p * k + r], a[q * k + r]);
                    a[p * k + r] = c * apr - s * aqr;
                    a[q * k + r] = s * apr + c * aqr;
                }
                for r in 0..k {
                    let (vrp, vrq) = (v[r * k + p], v[r * k + q]);
                    v[r * k + p] = c * vrp - s * vrq;
                    v[r * k + q] = s * vrp + c * vrq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| a[j * k + j].total_cmp(&a[i * k + i]));
    let mut rows = vec![0.0f64; k * k];
    for (r, &i) in order.iter().enumerate() {
        for c in 0..k {
            rows[r * k + c] = v[c * k + i];
        }
    }
    rows
}

/// Enabled dimensions, rotation (`k × k`), the multipliers it is for, and every frame's
/// rotated coordinates (column-major, `k × padded`).
type Axes = (Vec<u32>, Vec<f32>, Vec<f32>, Vec<f32>);

/// The principal axes of the enabled dimensions and every frame's rotated coordinates.
fn principal_axes(db: &Database) -> Option<Axes> {
    let m = db.schema().default_multipliers();
    let dims: Vec<u32> = (0..db.dims() as u32)
        .filter(|&d| m[d as usize] == 1.0)
        .collect();
    if dims.len() < 2 || m.iter().any(|&x| x != 0.0 && x != 1.0) {
        return None;
    }
    let k = dims.len();
    let frames = db.frames();
    let padded = db.padded_frames();
    let cols: Vec<&[f32]> = dims
        .iter()
        .map(|&d| db.feature_column(d as usize))
        .collect();
    let step = frames.div_ceil(100_000).max(1);
    let samples: Vec<usize> = (0..frames).step_by(step).collect();
    let n = samples.len() as f64;
    let mean: Vec<f64> = cols
        .iter()
        .map(|c| samples.iter().map(|&f| c[f] as f64).sum::<f64>() / n)
        .collect();
    let mut cov = vec![0.0f64; k * k];
    let mut x = vec![0.0f64; k];
    for &f in &samples {
        for i in 0..k {
            x[i] = cols[i][f] as f64 - mean[i];
        }
        for i in 0..k {
            for j in i..k {
                cov[i * k + j] += x[i] * x[j];
            }
        }
    }
    for i in 0..k {
        for j in 0..i {
            cov[i * k + j] = cov[j * k + i];
        }
    }
    let rot64 = symmetric_eigenvectors(cov, k);
    let rotation: Vec<f32> = (0..k * k)
        .map(|at| rot64[(at % k) * k + at / k] as f32)
        .collect();
    let mut rotated = vec![0.0f32; k * padded];
    let mut r = vec![0.0f32; k];
    for f in 0..frames {
        rotate(&rotation, k, |j| cols[j][f], &mut r);
        for (i, &v) in r.iter().enumerate() {
            rotated[i * padded + f] = v;
        }
    }
    Some((dims, rotation, m, rotated))
}

/// `out = R·x` for the column-major `k × k` rotation `R` and `x_j = value(j)`: column by
/// column, each coordinate summed over `j` in ascending order, so frames (at build time) and
/// queries (per search) are rotated with identical rounding.
#[inline]
pub fn rotate(rotation: &[f32], k: usize, value: impl Fn(usize) -> f32, out: &mut [f32]) {
    let out = &mut out[..k];
    out.fill(0.0);
    for (j, col) in rotation.chunks_exact(k).enumerate() {
        let x = value(j);
        for (o, &c) in out.iter_mut().zip(col) {
            *o += c * x;
        }
    }
}

/// Boxes of every level from per-slot coordinates (`coord(slot, d)`, asked only for the
/// slots `include` admits), with the node layout of `shape`.
fn boxes(
    shape: &[Level],
    dims: usize,
    include: impl Fn(usize) -> bool,
    coord: impl Fn(usize, usize) -> f32,
) -> Vec<Level> {
    let mut out: Vec<Level> = Vec::with_capacity(shape.len());
    for (li, s) in shape.iter().enumerate() {
        let groups = s.nodes.div_ceil(FANOUT);
        let mut lo = vec![f32::INFINITY; dims * groups * FANOUT];
        let mut hi = vec![f32::NEG_INFINITY; dims * groups * FANOUT];
        for n in 0..s.nodes {
            for d in 0..dims {
                let at = s.at(d, n, dims);
                if li == 0 {
                    for slot in n * BLOCK..(n + 1) * BLOCK {
                        if !include(slot) {
                            continue;
                        }
                        let v = coord(slot, d);
                        lo[at] = lo[at].min(v);
                        hi[at] = hi[at].max(v);
                    }
                } else {
                    // The children's half-precision boxes already enclose their frames.
                    let below: &Level = &out[li - 1];
                    for c in n * FANOUT..((n + 1) * FANOUT).min(below.nodes) {
                        let bat = below.at(d, c, dims);
                        lo[at] = lo[at].min(f32::from(below.lo[bat]));
                        hi[at] = hi[at].max(f32::from(below.hi[bat]));
                    }
                }
            }
        }
        out.push(Level {
            nodes: s.nodes,
            lo: lo.into_iter().map(f16_down).collect(),
            hi: hi.into_iter().map(f16_up).collect(),
            ..Level::default()
        });
    }
    out
}

/// The largest half-precision value not above `x` (a box minimum rounded outwards).
pub fn f16_down(x: f32) -> f16 {
    let h = f16::from_f32(x);
    if f32::from(h) <= x {
        return h;
    }
    let b = h.to_bits();
    f16::from_bits(match b {
        0x0000 | 0x8000 => 0x8001,
        b if b & 0x8000 == 0 => b - 1,
        b => b + 1,
    })
}

/// The smallest half-precision value not below `x` (a box maximum rounded outwards).
pub fn f16_up(x: f32) -> f16 {
    let h = f16::from_f32(x);
    if f32::from(h) >= x {
        return h;
    }
    let b = h.to_bits();
    f16::from_bits(match b {
        0x0000 | 0x8000 => 0x0001,
        b if b & 0x8000 == 0 => b + 1,
        b => b - 1,
    })
}

/// The pruned search's acceleration structure over a database's features: a hierarchy of
/// boxes whose `levels[0]` are the 16-frame blocks and whose last level the roots. Built
/// once per database ([`SearchIndex::new`]); the crowd's [`LocomotionData`](crate::runtime::locomotion::LocomotionData)
/// and the search functions read it.
///
/// ```
/// use footfall::prelude::*;
///
/// let db = Database::open("tests/golden/tiny_v1.ffdb")?; // the tests' small database
/// let index = SearchIndex::new(&db); // PCA, KD order, boxes: about 0.1 s per 17 k frames
/// let library = LocomotionData::new(db, index)?; // takes both (or `Arc`s of them)
/// # let _ = library;
/// # Ok::<(), footfall::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct SearchIndex {
    /// Principal-axis boxes for default-weighted queries (KD-tree layout only).
    pub pca: Option<Pca>,
    /// Levels, finest first.
    pub levels: Vec<Level>,
    /// Feature dimensions.
    pub dims: usize,
    /// Database dimension stored at each position of the index's copies and boxes: the
    /// dimensions default-weighted queries score, most telling first, then the rest, so
    /// such a query reads a block front to back.
    pub dim_order: Vec<u32>,
    /// Position of each database dimension in `dim_order`.
    pub dim_position: Vec<u32>,
    /// The axes of [`SearchIndex::locality_key`].
    pub locality: LocalityAxes,
    /// How blocks were formed.
    pub layout: Layout,
    /// Frames of the database the index was built for.
    pub frames: usize,
    /// Slots of the reordered copies (a multiple of 16; padding included).
    pub slots: usize,
    /// Frame held by each slot (`slots` entries; padding slots hold `u32::MAX`).
    pub slot_frame: Vec<u32>,
    /// Features in slot order, block-major: block `b`'s dimension at position `p` (see
    /// `dim_order`) holds its 16 values at `(b·dims + p)·16`, so scoring a block reads one
    /// contiguous run of memory.
    pub features: Vec<f32>,
    /// Frame flags in slot order.
    pub flags: Vec<u32>,
    /// Frame tags in slot order.
    pub tags: Vec<u64>,
    /// Stop distance in slot order.
    pub stop: Vec<f32>,
    /// Speed in slot order.
    pub speed: Vec<f32>,
}

/// Three axes over the database's dimensions and the range of the frames on each, for
/// [`SearchIndex::locality_key`].
#[derive(Debug, Clone, Default)]
pub struct LocalityAxes {
    /// Axis `a`'s weight of dimension `d` at `a·dims + d`.
    pub weights: Vec<f32>,
    /// Smallest frame coordinate per axis.
    pub lo: [f32; 3],
    /// One over the coordinate range per axis (0 for a flat axis).
    pub inv: [f32; 3],
}

impl LocalityAxes {
    /// The first three axes of `top` boxes: principal axes (`pca`) or index positions.
    fn new(dims: usize, top: &Level, top_dims: usize, axis: impl Fn(usize, usize) -> f32) -> Self {
        let mut l = LocalityAxes {
            weights: vec![0.0; 3 * dims],
            ..LocalityAxes::default()
        };
        for a in 0..3.min(top_dims) {
            for d in 0..dims {
                l.weights[a * dims + d] = axis(a, d);
            }
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for n in 0..top.nodes {
                lo = lo.min(f32::from(top.lo[top.at(a, n, top_dims)]));
                hi = hi.max(f32::from(top.hi[top.at(a, n, top_dims)]));
            }
            if lo < hi {
                l.lo[a] = lo;
                l.inv[a] = 1.0 / (hi - lo);
            }
        }
        l
    }
}

/// Orders `slots` (the frames of slots `offset..offset + slots.len()`, `offset` a multiple
/// of 16) by recursive splits on the dimension of largest weighted spread, so every 16
/// consecutive slots form a leaf. Every split falls on a multiple of the largest node
/// capacity (16, 256, 4096, … slots) found strictly inside the range, nearest its middle:
/// then every node of the fixed 16-ary level structure that the range covers is one
/// subtree, and its box as tight as the split allows.
fn kd_order(slots: &mut [u32], offset: usize, features: &[f32], padded: usize, weights: &[f32]) {
    let n = slots.len();
    if n <= BLOCK {
        return;
    }
    let dims = weights.len();
    // Dimension of largest weighted spread over this range.
    let mut best = (0usize, -1.0f32);
    for d in 0..dims {
        if weights[d] <= 0.0 {
            continue;
        }
        let col = &features[d * padded..];
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &f in slots.iter() {
            let v = col[f as usize];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let spread = (hi - lo) * weights[d].sqrt();
        if spread > best.1 {
            best = (d, spread);
        }
    }
    let (start, end) = (offset, offset + n);
    // Largest capacity with a multiple strictly inside (start, end); 16 always has one.
    let inside = |unit: usize| (end - 1) / unit * unit > start;
    let mut unit = BLOCK;
    while inside(unit * FANOUT) {
        unit *= FANOUT;
    }
    let first = start.div_ceil(unit) * unit;
    let first = if first == start { start + unit } else { first };
    let last = (end - 1) / unit * unit;
    let split = ((start + n / 2 + unit / 2) / unit * unit).clamp(first, last);
    let mid = split - start;
    let col = &features[best.0 * padded..];
    slots.select_nth_unstable_by(mid, |&a, &b| {
        col[a as usize].total_cmp(&col[b as usize]).then(a.cmp(&b))
    });
    let (left, right) = slots.split_at_mut(mid);
    kd_order(left, start, features, padded, weights);
    kd_order(right, split, features, padded, weights);
}

/// Slot order of the KD-tree layout: every frame in KD order, padded with `u32::MAX` to a
/// multiple of 16.
fn kd_slots(db: &Database, features: &[f32], weights: &[f32]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..db.frames() as u32).collect();
    kd_order(&mut order, 0, features, db.padded_frames(), weights);
    order.resize(db.padded_frames(), u32::MAX);
    order
}

impl SearchIndex {
    /// Builds the index of a database with the given block layout (the KD-tree is split
    /// for the schema's default multipliers; any multipliers stay exact).
    pub fn with_layout(db: &Database, layout: Layout) -> SearchIndex {
        let dims = db.dims();
        let frames = db.frames();
        let padded = db.padded_frames();
        let axes = if layout == Layout::KdTree {
            principal_axes(db)
        } else {
            None
        };
        let slot_frame: Vec<u32> = match (layout, &axes) {
            (Layout::Temporal, _) => (0..padded as u32)
                .map(|f| if (f as usize) < frames { f } else { u32::MAX })
                .collect(),
            (Layout::KdTree, Some((dims_a, _, _, rotated))) => {
                kd_slots(db, rotated, &vec![1.0; dims_a.len()])
            }
            (Layout::KdTree, None) => {
                kd_slots(db, db.features(), &db.schema().default_multipliers())
            }
        };
        let slots = slot_frame.len();
        let mut default = ActiveDims::default();
        let m = db.schema().default_multipliers();
        default.set(&vec![0.0; dims], &m, db.dim_spread());
        let mut dim_order = default.dims().to_vec();
        dim_order.extend((0..dims as u32).filter(|&d| m[d as usize] <= 0.0));
        let mut dim_position = vec![0u32; dims];
        for (p, &d) in dim_order.iter().enumerate() {
            dim_position[d as usize] = p as u32;
        }
        let mut features = vec![0.0f32; dims * slots];
        for (p, &d) in dim_order.iter().enumerate() {
            let col = db.feature_column(d as usize);
            for (slot, &f) in slot_frame.iter().enumerate() {
                if f != u32::MAX {
                    features[((slot / BLOCK) * dims + p) * BLOCK + slot % BLOCK] = col[f as usize];
                }
            }
        }
        let gather = |col: &[u32]| -> Vec<u32> {
            slot_frame
                .iter()
                .map(|&f| if f == u32::MAX { 0 } else { col[f as usize] })
                .collect()
        };
        let flags = gather(db.frame_flags());
        let tags: Vec<u64> = slot_frame
            .iter()
            .map(|&f| {
                if f == u32::MAX {
                    0
                } else {
                    db.frame_tags()[f as usize]
                }
            })
            .collect();
        let gather_f = |col: &[f32]| -> Vec<f32> {
            slot_frame
                .iter()
                .map(|&f| if f == u32::MAX { 0.0 } else { col[f as usize] })
                .collect()
        };
        let stop = gather_f(db.stop_distance());
        let speed = gather_f(db.speed());

        // Filter summaries per node; the boxes come after, from `boxes`.
        let blocks = slots / BLOCK;
        let summary = (0..blocks)
            .map(|b| {
                (b * BLOCK..(b + 1) * BLOCK)
                    .filter(|&slot| slot_frame[slot] != u32::MAX)
                    .map(|slot| {
                        Summary::frame(
                            slot_frame[slot],
                            flags[slot],
                            tags[slot],
                            stop[slot],
                            speed[slot],
                        )
                    })
                    .fold(Summary::EMPTY, Summary::merge)
            })
            .collect();
        let mut levels = vec![Level {
            nodes: blocks,
            summary,
            ..Level::default()
        }];
        while levels.last().expect("level 0").nodes > 64 {
            let below = levels.last().expect("a level");
            let nodes = below.nodes.div_ceil(FANOUT);
            let summary = (0..nodes)
                .map(|p| {
                    below.summary[p * FANOUT..((p + 1) * FANOUT).min(below.nodes)]
                        .iter()
                        .fold(Summary::EMPTY, |a, &c| a.merge(c))
                })
                .collect();
            levels.push(Level {
                nodes,
                summary,
                ..Level::default()
            });
        }
        let real = |slot: usize| slot_frame[slot] != u32::MAX;
        let original = boxes(&levels, dims, real, |slot, d| {
            features[((slot / BLOCK) * dims + d) * BLOCK + slot % BLOCK]
        });
        for (level, b) in levels.iter_mut().zip(original) {
            level.lo = b.lo;
            level.hi = b.hi;
        }
        let pca = axes.map(|(dims_a, rotation, multipliers, rotated)| {
            let k = dims_a.len();
            let rotated_at =
                |slot: usize, d: usize| rotated[d * padded + slot_frame[slot] as usize];
            let conditioned = conditions(db)
                .into_iter()
                .map(|condition| BoxSet {
                    condition,
                    levels: boxes(
                        &levels,
                        k,
                        |slot| real(slot) && condition.admits(flags[slot]),
                        rotated_at,
                    ),
                })
                .collect();
            let max_norm = (0..frames)
                .map(|f| {
                    dims_a
                        .iter()
                        .map(|&d| (db.feature_column(d as usize)[f] as f64).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(0.0f64, f64::max) as f32
                * 1.0001;
            Pca {
                levels: boxes(&levels, k, real, rotated_at),
                conditioned,
                max_norm,
                dims: dims_a,
                rotation,
                multipliers,
            }
        });
        let top = levels.len() - 1;
        let locality = match &pca {
            Some(p) => LocalityAxes::new(dims, &p.levels[top], p.k(), |a, d| {
                p.dims
                    .iter()
                    .position(|&x| x as usize == d)
                    .map_or(0.0, |j| p.rotation[j * p.k() + a])
            }),
            None => LocalityAxes::new(dims, &levels[top], dims, |a, d| {
                if dim_order[a] as usize == d { 1.0 } else { 0.0 }
            }),
        };
        SearchIndex {
            pca,
            levels,
            dims,
            dim_order,
            dim_position,
            locality,
            layout,
            frames,
            slots,
            slot_frame,
            features,
            flags,
            tags,
            stop,
            speed,
        }
    }

    /// A key that puts nearby queries next to each other: the query's position on the
    /// index's three leading axes (principal axes, or the most telling dimensions),
    /// quantised to 10 bits each and interleaved (Morton order). A batch searches its
    /// requests in this order within each priority, so consecutive searches find the
    /// nodes and blocks they share still in cache. A query of the wrong length gets 0.
    pub fn locality_key(&self, features: &[f32]) -> u32 {
        let k = &self.locality;
        if features.len() != self.dims {
            return 0;
        }
        let mut key = 0u32;
        for a in 0..3 {
            let w = &k.weights[a * self.dims..(a + 1) * self.dims];
            let c: f32 = w.iter().zip(features).map(|(w, x)| w * x).sum();
            let t = ((c - k.lo[a]) * k.inv[a]).clamp(0.0, 1.0);
            let q = if t.is_nan() { 0 } else { (t * 1023.0) as u32 };
            for bit in 0..10 {
                key |= ((q >> bit) & 1) << (3 * bit + a as u32);
            }
        }
        key
    }

    /// Builds the default index (KD-tree blocks: see docs/search.md for the measurement).
    pub fn new(db: &Database) -> SearchIndex {
        SearchIndex::with_layout(db, Layout::KdTree)
    }

    /// Bytes the index holds.
    pub fn bytes(&self) -> usize {
        let boxes = |levels: &[Level]| -> usize {
            levels.iter().map(|l| 2 * (l.lo.len() + l.hi.len())).sum()
        };
        let summaries: usize = self
            .levels
            .iter()
            .map(|l| l.nodes * std::mem::size_of::<Summary>())
            .sum();
        let pca = self.pca.as_ref().map_or(0, |p| {
            let sets: usize = p.conditioned.iter().map(|b| boxes(&b.levels)).sum();
            boxes(&p.levels) + sets + 4 * (p.rotation.len() + p.dims.len())
        });
        boxes(&self.levels) + summaries + pca + self.slots * (4 * self.dims + 4 + 4 + 8 + 4 + 4)
    }
}

#[cfg(test)]
mod tests {
    use super::symmetric_eigenvectors;

    #[test]
    fn eigenvectors_diagonalise_and_a_matrix_that_is_not_finite_keeps_the_identity() {
        // [[2, 1], [1, 2]]: eigenvalues 3 (axis (1, 1)/√2) and 1 (axis (1, −1)/√2).
        let rows = symmetric_eigenvectors(vec![2.0, 1.0, 1.0, 2.0], 2);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((rows[0].abs() - h).abs() < 1e-12 && (rows[1].abs() - h).abs() < 1e-12);
        assert!(
            rows[0] * rows[1] > 0.0,
            "the first axis is the larger eigenvalue's"
        );
        assert!(rows[2] * rows[3] < 0.0);
        for bad in [f64::NAN, f64::INFINITY] {
            let rows = symmetric_eigenvectors(vec![2.0, bad, bad, 2.0], 2);
            assert_eq!(rows, vec![1.0, 0.0, 0.0, 1.0]);
        }
    }
}
