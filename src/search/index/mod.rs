//! The search index: a hierarchy of boxes over 16-frame blocks, baked into the database
//! and read in place ([`Database::index`]).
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
//! only the frames the usual filters admit (flag conditions); other multipliers use the
//! boxes in the original coordinates. [`Layout::Temporal`] keeps the database's own order
//! (blocks of consecutive frames), as a baseline.
//!
//! Boxes are stored in groups of 16 siblings, dimension by dimension within a group, so the
//! lower bounds of a node's 16 children are computed from one contiguous run of memory, 16
//! lanes at a time. The features themselves are stored in the index's slot order, block by
//! block, for the same reason. The bake builds all of it (`build`, with the `offline`
//! feature); opening a database only checks its sizes.

#[cfg(feature = "offline")]
pub mod build;
#[cfg(feature = "offline")]
mod kd;
#[cfg(feature = "offline")]
mod pca;

use half::f16;

use crate::db::format::SectionKind;
use crate::db::{Database, IndexInfo, IndexTables};

use super::query::Filter;

pub use crate::db::format::{FANOUT, Layout};

/// What a node's frames have, for the filter: whole nodes whose frames no filter could
/// accept are skipped without their bound.
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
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
    /// Zero (the record's size is `format::SUMMARY_SIZE`).
    pub reserved: [u32; 3],
}

const _: () = assert!(std::mem::size_of::<Summary>() == crate::db::format::SUMMARY_SIZE);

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
        reserved: [0; 3],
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
            reserved: [0; 3],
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
            reserved: [0; 3],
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

/// One level's boxes in one box set: node `n`'s coordinate `d` at [`LevelBoxes::at`]`(d, n)`
/// of `lo` and `hi`, so the 16 children of one parent share one contiguous run. A node
/// without frames has an empty box (`lo = +∞`, `hi = −∞`). Half precision, rounded outwards
/// from the frames' values (half the bytes to stream; the box only grows, so its bound
/// stays a lower bound).
#[derive(Debug, Clone, Copy)]
pub struct LevelBoxes<'a> {
    /// Nodes on the level.
    pub nodes: usize,
    /// Coordinates per box (dimensions, or principal axes).
    pub dims: usize,
    /// Box minima.
    pub lo: &'a [f16],
    /// Box maxima.
    pub hi: &'a [f16],
}

impl LevelBoxes<'_> {
    /// Position of node `n`'s coordinate `d` in `lo` and `hi`.
    #[inline]
    pub fn at(&self, d: usize, n: usize) -> usize {
        box_at(d, n, self.dims)
    }
}

/// Position of node `n`'s coordinate `d` in a level's boxes of `dims` coordinates.
#[inline]
pub(crate) fn box_at(d: usize, n: usize, dims: usize) -> usize {
    ((n / FANOUT) * dims + d) * FANOUT + n % FANOUT
}

/// Which boxes bound a search's nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxSet {
    /// Boxes in the original dimensions (any multipliers).
    Original,
    /// Principal-axis boxes over every frame.
    Principal,
    /// Principal-axis boxes over the frames that meet condition `i`.
    Conditioned(usize),
}

/// Boxes in principal-component coordinates, for queries with the schema's default
/// multipliers (every enabled dimension weighted 1).
///
/// Rotating the enabled dimensions onto their principal axes changes no distance (the
/// rotation is orthonormal), but the database's frames lie close to a few of those axes, so
/// boxes in the rotated space are far tighter and prune far more. Leaves are still scored
/// in the original space, so costs are exactly brute force's.
#[derive(Debug, Clone, Copy)]
pub struct Pca<'a> {
    /// The enabled dimensions, in order.
    pub dims: &'a [u32],
    /// Rotation, `k × k` column-major: entry `(i, j)` at `j·k + i` is the weight of enabled
    /// dimension `j` in principal axis `i` (largest variance first), so rotating a query
    /// is `k` vectorised column updates.
    pub rotation: &'a [f32],
    /// The multipliers the rotation is valid for (1 on `dims`, 0 elsewhere).
    pub multipliers: &'a [f32],
    /// The largest Euclidean norm of a frame's enabled dimensions (for
    /// [`Pca::rounding_slack`]).
    pub max_norm: f32,
    /// The flag conditions with boxes of their own: `require`, `forbid` pairs.
    conditions: &'a [u32],
}

impl Pca<'_> {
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

    /// The flag conditions that have boxes of their own.
    pub fn conditions(&self) -> impl Iterator<Item = FlagCondition> + '_ {
        self.conditions.chunks_exact(2).map(|c| FlagCondition {
            require: c[0],
            forbid: c[1],
        })
    }

    /// The tightest boxes valid for a filter: those of the most specific condition every
    /// frame the filter accepts meets (a node's box then leaves out frames the filter
    /// rejects anyway), or the boxes over all frames.
    pub fn boxes_for(&self, filter: &Filter) -> BoxSet {
        self.conditions()
            .enumerate()
            .filter(|(_, c)| c.implied_by(filter))
            .max_by_key(|(i, c)| ((c.require | c.forbid).count_ones(), std::cmp::Reverse(*i)))
            .map_or(BoxSet::Principal, |(i, _)| BoxSet::Conditioned(i))
    }
}

/// The pruned search's acceleration structure over a database's features, baked into the
/// file and read in place: a hierarchy of boxes whose level 0 are the 16-frame blocks and
/// whose last level the roots, the features and filter channels in the index's slot
/// order, and the principal axes. A view: [`Database::index`] makes one in a few
/// nanoseconds, without allocating.
///
/// ```
/// use footfall::prelude::*;
///
/// let db = Database::open("tests/golden/tiny_v2.ffdb")?; // the tests' small database
/// let index = db.index(); // read in place: no build
/// assert_eq!(index.frames(), db.frames());
/// println!("{} levels, {} bytes", index.levels(), index.bytes());
/// # Ok::<(), footfall::Error>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct SearchIndex<'a> {
    info: &'a IndexInfo,
    dims: usize,
    frames: usize,
    slots: usize,
    tables: &'a [u32],
    layout: IndexTables,
    boxes: &'a [f16],
    summaries: &'a [Summary],
    slot_map: &'a [u32],
    features: &'a [f32],
    flags: &'a [u32],
    tags: &'a [u64],
    stop: &'a [f32],
    speed: &'a [f32],
}

impl<'a> SearchIndex<'a> {
    /// The index of an open database (its sections were checked at open).
    pub(crate) fn of(db: &'a Database) -> SearchIndex<'a> {
        let info = db.index_info();
        SearchIndex {
            info,
            dims: db.dims(),
            frames: db.frames(),
            slots: db.padded_frames(),
            tables: db.cast(SectionKind::Index),
            layout: IndexTables::new(db.dims(), info.pca_dims, info.box_sets),
            boxes: db.cast(SectionKind::Boxes),
            summaries: db.cast(SectionKind::Summaries),
            slot_map: db.cast(SectionKind::Slots),
            features: db.cast(SectionKind::Features),
            flags: db.cast(SectionKind::SlotFlags),
            tags: db.cast(SectionKind::SlotTags),
            stop: db.cast(SectionKind::SlotStop),
            speed: db.cast(SectionKind::SlotSpeed),
        }
    }

    /// How frames were grouped into blocks.
    pub fn layout(&self) -> Layout {
        self.info.layout
    }

    /// Feature dimensions.
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// Frames of the database.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Slots (the padded frames: a multiple of 16).
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Levels, finest (the blocks) first.
    pub fn levels(&self) -> usize {
        self.info.nodes.len()
    }

    /// Nodes on `level`.
    pub fn nodes(&self, level: usize) -> usize {
        self.info.nodes[level]
    }

    /// Filter summaries of `level`'s nodes.
    pub fn summaries(&self, level: usize) -> &'a [Summary] {
        let start = self.info.summary_start[level];
        &self.summaries[start..start + self.info.nodes[level]]
    }

    /// The boxes of `level` in a box set (the principal sets only when [`SearchIndex::pca`]
    /// is some).
    pub fn boxes(&self, set: BoxSet, level: usize) -> LevelBoxes<'a> {
        let (i, dims) = match set {
            BoxSet::Original => (0, self.dims),
            BoxSet::Principal => (1, self.info.pca_dims),
            BoxSet::Conditioned(c) => (2 + c, self.info.pca_dims),
        };
        let nodes = self.info.nodes[level];
        let len = nodes.div_ceil(FANOUT) * FANOUT * dims;
        let start = self.info.box_start[i][level];
        LevelBoxes {
            nodes,
            dims,
            lo: &self.boxes[start..start + len],
            hi: &self.boxes[start + len..start + 2 * len],
        }
    }

    /// The principal axes and their boxes (KD-tree layout, default multipliers 0 or 1).
    pub fn pca(&self) -> Option<Pca<'a>> {
        let t = &self.layout;
        (self.info.pca_dims > 0).then(|| Pca {
            dims: &self.tables[t.pca_dims..t.rotation],
            rotation: bytemuck::cast_slice(&self.tables[t.rotation..t.multipliers]),
            multipliers: bytemuck::cast_slice(&self.tables[t.multipliers..t.locality]),
            max_norm: self.info.max_norm,
            conditions: &self.tables[t.conditions..t.end],
        })
    }

    /// Database dimension stored at each position of a block: the dimensions
    /// default-weighted queries score, most telling first, then the rest, so such a query
    /// reads a block front to back.
    pub fn dim_order(&self) -> &'a [u32] {
        &self.tables[self.layout.dim_order..self.layout.pca_dims]
    }

    /// Position of each database dimension in [`SearchIndex::dim_order`].
    pub fn dim_position(&self) -> &'a [u32] {
        &self.info.dim_position
    }

    /// Frame held by each slot (padding slots hold `u32::MAX`).
    pub fn slot_frame(&self) -> &'a [u32] {
        &self.slot_map[..self.slots]
    }

    /// Slot holding each frame (padding frames: `u32::MAX`).
    pub fn frame_slot(&self) -> &'a [u32] {
        &self.slot_map[self.slots..]
    }

    /// Features in slot order, block-major: block `b`'s dimension at position `p` (see
    /// [`SearchIndex::dim_order`]) holds its 16 values at `(b·dims + p)·16`, so scoring a
    /// block reads one contiguous run of memory.
    pub fn features(&self) -> &'a [f32] {
        self.features
    }

    /// Frame flags in slot order.
    pub fn flags(&self) -> &'a [u32] {
        self.flags
    }

    /// Frame tags in slot order.
    pub fn tags(&self) -> &'a [u64] {
        self.tags
    }

    /// Stop distances in slot order.
    pub fn stop(&self) -> &'a [f32] {
        self.stop
    }

    /// Speeds in slot order.
    pub fn speed(&self) -> &'a [f32] {
        self.speed
    }

    /// A key that puts nearby queries next to each other: the query's position on the
    /// index's three leading axes (principal axes, or the most telling dimensions),
    /// quantised to 10 bits each and interleaved (Morton order). A batch searches its
    /// requests in this order within each priority, so consecutive searches find the
    /// nodes and blocks they share still in cache. A query of the wrong length gets 0.
    pub fn locality_key(&self, features: &[f32]) -> u32 {
        if features.len() != self.dims {
            return 0;
        }
        let weights: &[f32] =
            bytemuck::cast_slice(&self.tables[self.layout.locality..self.layout.conditions]);
        let mut key = 0u32;
        for a in 0..3 {
            let w = &weights[a * self.dims..(a + 1) * self.dims];
            let c: f32 = w.iter().zip(features).map(|(w, x)| w * x).sum();
            let t = ((c - self.info.locality_lo[a]) * self.info.locality_inv[a]).clamp(0.0, 1.0);
            let q = if t.is_nan() { 0 } else { (t * 1023.0) as u32 };
            for bit in 0..10 {
                key |= ((q >> bit) & 1) << (3 * bit + a as u32);
            }
        }
        key
    }

    /// Bytes the index's sections take in the file (the features included).
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.tables)
            + std::mem::size_of_val(self.boxes)
            + std::mem::size_of_val(self.summaries)
            + std::mem::size_of_val(self.slot_map)
            + std::mem::size_of_val(self.features)
            + std::mem::size_of_val(self.flags)
            + std::mem::size_of_val(self.tags)
            + std::mem::size_of_val(self.stop)
            + std::mem::size_of_val(self.speed)
    }
}
