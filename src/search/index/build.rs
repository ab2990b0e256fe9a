//! Building the search index (at bake time): the slot order, the features and filter
//! channels in that order, the principal axes, the boxes of every level and box set, and
//! the node summaries, as the sections the file stores them in.

use half::f16;
use rayon::prelude::*;
use zerocopy::IntoBytes;
use zerocopy::little_endian::{F32, U32};

use crate::db::IndexTables;
use crate::db::format::{BLOCK, FANOUT, IndexHeader, Layout, MAX_BOX_SETS, SectionKind};
use crate::search::kernel::ActiveDims;

use super::{FlagCondition, Summary, box_at, kd, pca};

/// What the index is built from: the database's columns in frame order.
#[derive(Debug, Clone, Copy)]
pub struct IndexInput<'a> {
    /// Frames.
    pub frames: usize,
    /// Frames rounded up to a multiple of 16.
    pub padded: usize,
    /// Feature dimensions.
    pub dims: usize,
    /// Features, column-major in frame order: dimension `d` of frame `f` at `d·padded + f`.
    pub features: &'a [f32],
    /// Frame flags (`padded` values).
    pub flags: &'a [u32],
    /// Frame tags.
    pub tags: &'a [u64],
    /// Stop distances.
    pub stop: &'a [f32],
    /// Speeds.
    pub speed: &'a [f32],
    /// The schema's default multipliers.
    pub multipliers: &'a [f32],
    /// Per dimension the group weight folded into the features (`Database::dim_spread`).
    pub spread: &'a [f32],
    /// Flag conditions to keep principal-axis boxes for, over only the frames that meet
    /// each (a search whose filter implies one is bounded by those boxes): the filters the
    /// runtime will ask ([`standard_box_sets`] for locomotion). At most `MAX_BOX_SETS`.
    pub box_sets: &'a [FlagCondition],
}

impl IndexInput<'_> {
    /// Dimension `d` over every frame (padded).
    pub(super) fn column(&self, d: usize) -> &[f32] {
        &self.features[d * self.padded..(d + 1) * self.padded]
    }
}

/// A built index: the contents of the database's index sections.
#[derive(Debug, Clone)]
pub struct BuiltIndex {
    header: IndexHeader,
    tables: Vec<u32>,
    slots: Vec<u32>,
    summaries: Vec<Summary>,
    boxes: Vec<f16>,
    features: Vec<f32>,
    flags: Vec<u32>,
    tags: Vec<u64>,
    stop: Vec<f32>,
    speed: Vec<f32>,
}

impl BuiltIndex {
    /// Principal axes (0: none).
    pub fn pca_dims(&self) -> usize {
        self.header.pca_dims.get() as usize
    }

    /// Flag-condition box sets.
    pub fn box_sets(&self) -> usize {
        self.header.box_sets.get() as usize
    }

    /// The sections, with their bytes.
    pub fn sections(&self) -> Vec<(SectionKind, &[u8])> {
        vec![
            (SectionKind::Features, self.features.as_bytes()),
            (SectionKind::Boxes, bytemuck::cast_slice(&self.boxes)),
            (SectionKind::Index, bytemuck::cast_slice(&self.tables)),
            (SectionKind::Slots, self.slots.as_bytes()),
            (
                SectionKind::Summaries,
                bytemuck::cast_slice(&self.summaries),
            ),
            (SectionKind::SlotFlags, self.flags.as_bytes()),
            (SectionKind::SlotTags, self.tags.as_bytes()),
            (SectionKind::SlotStop, self.stop.as_bytes()),
            (SectionKind::SlotSpeed, self.speed.as_bytes()),
        ]
    }
}

/// Frames that fail a condition are left out of its boxes at least this often (in frames
/// per frame of the database) for the condition to get boxes of its own.
const MIN_SHARE: usize = 50;

/// The conditions locomotion's filters imply, for which the bake keeps boxes: transitions
/// allowed (a foot planted, not in an end zone), and that with exactly one planted set of
/// legs, for every set at least one frame in [`MIN_SHARE`] has (the most common first, at
/// most [`MAX_BOX_SETS`]). `flags` are the frames' (real frames only).
pub fn standard_box_sets(flags: &[u32]) -> Vec<FlagCondition> {
    use crate::db::format::frame_flags::{END_ZONE, PLANTED_SHIFT, TRANSITION_ALLOWED};
    let transitions = FlagCondition {
        require: TRANSITION_ALLOWED,
        forbid: END_ZONE,
    };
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
    let mut sets: Vec<(u32, usize)> = count
        .into_iter()
        .filter(|&(set, n)| set != 0 && n * MIN_SHARE >= flags.len())
        .collect();
    sets.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    for (set, _) in sets.into_iter().take(MAX_BOX_SETS - out.len()) {
        out.push(FlagCondition {
            require: TRANSITION_ALLOWED | set << PLANTED_SHIFT,
            forbid: END_ZONE | (legs & !set) << PLANTED_SHIFT,
        });
    }
    out
}

/// One level's boxes while building.
struct Boxes {
    lo: Vec<f16>,
    hi: Vec<f16>,
}

/// Boxes of every level (`nodes` per level) from per-slot coordinates (`coord(slot, d)`,
/// asked only for the slots `include` admits).
fn boxes(
    nodes: &[usize],
    dims: usize,
    include: impl Fn(usize) -> bool,
    coord: impl Fn(usize, usize) -> f32,
) -> Vec<Boxes> {
    let mut out: Vec<Boxes> = Vec::with_capacity(nodes.len());
    for (li, &count) in nodes.iter().enumerate() {
        let groups = count.div_ceil(FANOUT);
        let mut lo = vec![f32::INFINITY; dims * groups * FANOUT];
        let mut hi = vec![f32::NEG_INFINITY; dims * groups * FANOUT];
        for n in 0..count {
            if li == 0 {
                for slot in n * BLOCK..(n + 1) * BLOCK {
                    if !include(slot) {
                        continue;
                    }
                    for d in 0..dims {
                        let at = box_at(d, n, dims);
                        let v = coord(slot, d);
                        lo[at] = lo[at].min(v);
                        hi[at] = hi[at].max(v);
                    }
                }
                continue;
            }
            for d in 0..dims {
                let at = box_at(d, n, dims);
                {
                    // The children's half-precision boxes already enclose their frames.
                    let below = &out[li - 1];
                    for c in n * FANOUT..((n + 1) * FANOUT).min(nodes[li - 1]) {
                        let bat = box_at(d, c, dims);
                        lo[at] = lo[at].min(f32::from(below.lo[bat]));
                        hi[at] = hi[at].max(f32::from(below.hi[bat]));
                    }
                }
            }
        }
        out.push(Boxes {
            lo: lo.into_iter().map(f16_down).collect(),
            hi: hi.into_iter().map(f16_up).collect(),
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

/// The first three axes of the top level's boxes and the range of the frames on each:
/// weights (`3 × dims`), minima and inverse ranges (see `SearchIndex::locality_key`).
fn locality(
    dims: usize,
    top: &Boxes,
    top_nodes: usize,
    top_dims: usize,
    axis: impl Fn(usize, usize) -> f32,
) -> (Vec<f32>, [f32; 3], [f32; 3]) {
    let mut weights = vec![0.0; 3 * dims];
    let (mut los, mut invs) = ([0.0; 3], [0.0; 3]);
    for a in 0..3.min(top_dims) {
        for d in 0..dims {
            weights[a * dims + d] = axis(a, d);
        }
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for n in 0..top_nodes {
            lo = lo.min(f32::from(top.lo[box_at(a, n, top_dims)]));
            hi = hi.max(f32::from(top.hi[box_at(a, n, top_dims)]));
        }
        if lo < hi {
            los[a] = lo;
            invs[a] = 1.0 / (hi - lo);
        }
    }
    (weights, los, invs)
}

impl crate::db::Database {
    /// A copy of this database (in memory) with its search index rebuilt in another
    /// layout: the baselines of the benchmarks and tests ([`Layout::Temporal`]).
    pub fn with_index(&self, layout: Layout) -> crate::Result<crate::db::Database> {
        let (frames, padded, dims) = (self.frames(), self.padded_frames(), self.dims());
        let mut features = vec![0.0f32; dims * padded];
        let stored = self.features();
        for f in 0..frames {
            for d in 0..dims {
                features[d * padded + f] = stored.get(f, d);
            }
        }
        let schema = self.schema();
        let (multipliers, spread) = (schema.default_multipliers(), schema.dim_spread());
        // The box sets this database was baked with, else the standard ones.
        let box_sets: Vec<FlagCondition> = match self.index().pca() {
            Some(p) => p.conditions().collect(),
            None => standard_box_sets(&self.frame_flags()[..frames]),
        };
        let index = build(
            &IndexInput {
                frames,
                padded,
                dims,
                features: &features,
                flags: self.frame_flags(),
                tags: self.frame_tags(),
                stop: self.stop_distance(),
                speed: self.speed(),
                multipliers: &multipliers,
                spread: &spread,
                box_sets: &box_sets,
            },
            layout,
        );
        drop(features);
        let built = index.sections();
        let mut sections: Vec<(SectionKind, &[u8])> = SectionKind::ALL
            .into_iter()
            .filter(|k| !built.iter().any(|(b, _)| b == k))
            .map(|k| (k, self.section(k)))
            .collect();
        sections.extend(built.iter().copied());
        let counts = crate::db::format::Counts {
            pca_dims: index.pca_dims(),
            box_sets: index.box_sets(),
            ..self.counts()
        };
        crate::db::Database::from_bytes(&crate::db::write::assemble(counts, &sections))
    }
}

/// Builds the index with the given block layout (the KD-tree is split for the schema's
/// default multipliers; any multipliers stay exact). O(frames · log frames).
pub fn build(input: &IndexInput, layout: Layout) -> BuiltIndex {
    let dims = input.dims;
    let frames = input.frames;
    let padded = input.padded;
    let axes = if layout == Layout::KdTree {
        pca::principal_axes(input)
    } else {
        None
    };
    let slot_frame: Vec<u32> = match (layout, &axes) {
        (Layout::Temporal, _) => (0..padded as u32)
            .map(|f| if (f as usize) < frames { f } else { u32::MAX })
            .collect(),
        (Layout::KdTree, Some((dims_a, _, _, rotated))) => {
            kd::kd_slots(frames, padded, rotated, &vec![1.0; dims_a.len()])
        }
        (Layout::KdTree, None) => {
            // The weighted dimensions, frame-major.
            let split: Vec<usize> = (0..dims).filter(|&d| input.multipliers[d] > 0.0).collect();
            let weights: Vec<f32> = split.iter().map(|&d| input.multipliers[d]).collect();
            let mut points = vec![0.0f32; split.len() * frames];
            if !split.is_empty() {
                points
                    .par_chunks_mut(split.len())
                    .enumerate()
                    .for_each(|(f, p)| {
                        for (v, &d) in p.iter_mut().zip(&split) {
                            *v = input.column(d)[f];
                        }
                    });
            }
            kd::kd_slots(frames, padded, &points, &weights)
        }
    };
    let mut frame_slot = vec![u32::MAX; padded];
    for (slot, &f) in slot_frame.iter().enumerate() {
        if f != u32::MAX {
            frame_slot[f as usize] = slot as u32;
        }
    }
    let mut default = ActiveDims::default();
    let m = input.multipliers;
    default.set(&vec![0.0; dims], m, input.spread);
    let mut dim_order = default.dims().to_vec();
    dim_order.extend((0..dims as u32).filter(|&d| m[d as usize] <= 0.0));
    let mut features = vec![0.0f32; dims * padded];
    features
        .par_chunks_mut(dims * BLOCK)
        .zip(slot_frame.par_chunks(BLOCK))
        .for_each(|(block, frames)| {
            for (p, &d) in dim_order.iter().enumerate() {
                let col = input.column(d as usize);
                for (i, &f) in frames.iter().enumerate() {
                    if f != u32::MAX {
                        block[p * BLOCK + i] = col[f as usize];
                    }
                }
            }
        });
    let gather = |col: &[u32]| -> Vec<u32> {
        slot_frame
            .iter()
            .map(|&f| if f == u32::MAX { 0 } else { col[f as usize] })
            .collect()
    };
    let flags = gather(input.flags);
    let tags: Vec<u64> = slot_frame
        .iter()
        .map(|&f| {
            if f == u32::MAX {
                0
            } else {
                input.tags[f as usize]
            }
        })
        .collect();
    let gather_f = |col: &[f32]| -> Vec<f32> {
        slot_frame
            .iter()
            .map(|&f| if f == u32::MAX { 0.0 } else { col[f as usize] })
            .collect()
    };
    let stop = gather_f(input.stop);
    let speed = gather_f(input.speed);

    // Filter summaries per node, level by level.
    let nodes: Vec<usize> = crate::db::format::level_nodes(padded).collect();
    let mut levels: Vec<Vec<Summary>> = vec![
        (0..nodes[0])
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
            .collect(),
    ];
    for &count in &nodes[1..] {
        let below = levels.last().expect("level 0");
        let summary = (0..count)
            .map(|p| {
                below[p * FANOUT..((p + 1) * FANOUT).min(below.len())]
                    .iter()
                    .fold(Summary::EMPTY, |a, &c| a.merge(c))
            })
            .collect();
        levels.push(summary);
    }
    let summaries: Vec<Summary> = levels.into_iter().flatten().collect();

    let real = |slot: usize| slot_frame[slot] != u32::MAX;
    let original = || {
        boxes(&nodes, dims, real, |slot, p| {
            features[((slot / BLOCK) * dims + p) * BLOCK + slot % BLOCK]
        })
    };
    let top = nodes.len() - 1;
    let mut tables_pca: (Vec<u32>, Vec<f32>, Vec<FlagCondition>, f32) =
        (Vec::new(), Vec::new(), Vec::new(), 0.0);
    let (loc_weights, loc_lo, loc_inv);
    let mut sets;
    if let Some((dims_a, rotation, _, rotated)) = axes {
        let k = dims_a.len();
        let rotated_at = |slot: usize, d: usize| rotated[slot_frame[slot] as usize * k + d];
        let conds: Vec<FlagCondition> = input.box_sets.iter().take(MAX_BOX_SETS).copied().collect();
        // Every box set at once (each on its own), in set order.
        let everything = FlagCondition {
            require: 0,
            forbid: 0,
        };
        let principal: Vec<Vec<Boxes>> = std::iter::once(everything)
            .chain(conds.iter().copied())
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|c| {
                boxes(
                    &nodes,
                    k,
                    |slot| real(slot) && c.admits(flags[slot]),
                    rotated_at,
                )
            })
            .collect();
        sets = vec![original()];
        sets.extend(principal);
        let max_norm = (0..frames)
            .map(|f| {
                dims_a
                    .iter()
                    .map(|&d| (input.column(d as usize)[f] as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0f64, f64::max) as f32
            * 1.0001;
        (loc_weights, loc_lo, loc_inv) = locality(dims, &sets[1][top], nodes[top], k, |a, d| {
            dims_a
                .iter()
                .position(|&x| x as usize == d)
                .map_or(0.0, |j| rotation[j * k + a])
        });
        tables_pca = (dims_a, rotation, conds, max_norm);
    } else {
        sets = vec![original()];
        (loc_weights, loc_lo, loc_inv) = locality(dims, &sets[0][top], nodes[top], dims, |a, d| {
            if dim_order.get(a).is_some_and(|&x| x as usize == d) {
                1.0
            } else {
                0.0
            }
        });
    }
    let (pca_dims, rotation, conds, max_norm) = tables_pca;
    let header = IndexHeader {
        layout: U32::new(layout as u32),
        pca_dims: U32::new(pca_dims.len() as u32),
        box_sets: U32::new(conds.len() as u32),
        levels: U32::new(nodes.len() as u32),
        max_norm: F32::new(max_norm),
        locality_lo: loc_lo.map(F32::new),
        locality_inv: loc_inv.map(F32::new),
        reserved: [0; 20],
    };
    let t = IndexTables::new(dims, pca_dims.len(), conds.len());
    let mut tables: Vec<u32> = Vec::with_capacity(t.end);
    tables.extend(
        header
            .as_bytes()
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]])),
    );
    tables.extend(&dim_order);
    tables.extend(&pca_dims);
    tables.extend(rotation.iter().map(|x| x.to_bits()));
    tables.extend(m.iter().map(|x| x.to_bits()));
    tables.extend(loc_weights.iter().map(|x| x.to_bits()));
    for c in &conds {
        tables.extend([c.require, c.forbid]);
    }
    debug_assert_eq!(tables.len(), t.end);
    let mut boxes_out = Vec::new();
    for set in sets {
        for level in set {
            boxes_out.extend(level.lo);
            boxes_out.extend(level.hi);
        }
    }
    let mut slots = slot_frame;
    slots.extend(frame_slot);
    BuiltIndex {
        header,
        tables,
        slots,
        summaries,
        boxes: boxes_out,
        features,
        flags,
        tags,
        stop,
        speed,
    }
}
