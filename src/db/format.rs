//! The `.ffdb` file layout: every size and offset the bake writes and `open` checks is
//! defined here, once.
//!
//! ```text
//!  offset 0      ┌──────────────────────────────────────────────┐
//!                │ Header (128 bytes, little-endian)            │ magic "FFDB\r\n\x1a\n", version,
//!                │                                              │ counts, table offset, checksums
//!  128           ├──────────── zero padding to 64 ──────────────┤
//!                │ Section 0 (64-byte aligned)                  │
//!                ├──────────── zero padding to 64 ──────────────┤
//!                │ Section 1 ...                                │
//!                ├──────────── zero padding to 64 ──────────────┤
//!                │ Section table: section_count × 32 bytes      │ kind, element size, offset,
//!                │                                              │ length, xxh3-64 of the bytes
//!                └──────────────────────────────────────────────┘
//! ```
//!
//! * Every section starts at a multiple of 64 bytes, so a memory map (page aligned) or an
//!   aligned buffer gives every column its natural alignment and cache-line alignment.
//! * Column sections hold one value per frame (`frames` values, then zero padding up to
//!   `padded_frames`, a multiple of 16), so the search streams whole SIMD lanes.
//! * The section table comes last, so a writer streams the sections out as it makes them
//!   ([`crate::db::write::DatabaseWriter`]) and writes the table and the header at the end.
//! * The header carries an xxh3-64 of itself (with that field zeroed) and of the section
//!   table: `open` checks both, and every section's bounds, alignment and size against the
//!   counts ([`SectionKind::expected_length`]), in time independent of the number of
//!   frames. `verify` checks the checksum of every section and of the whole file, so any
//!   changed byte is found.
//!
//! Sections (`SectionKind`), `F` = frames, `P` = padded frames (also the number of the
//! search index's slots), `D` = feature dimensions, `L` = legs per character, `S` = strides,
//! `C` = clips, `K` = principal axes of the index (0 without), `B` = the index's box sets
//! ([`IndexHeader`]), `N` = nodes of all index levels ([`level_nodes`]):
//!
//! | kind | contents | size |
//! |---|---|---|
//! | `Schema` | JSON: feature names, groups, normalisation, weights, sample distances and times, tags, skeletons and rigs | any |
//! | `Clips` | `ClipRecord` per clip | C × 64 |
//! | `Features` | feature matrix in the index's slot order, block-major: slot block `b`'s dimension at index position `p` holds its 16 values at `(b·D + p)·16` (normalised, weights folded in) | D × P × 4 |
//! | `Boxes` | index boxes, half precision: per box set (the original dimensions, then if `K > 0` the principal axes over all frames and over each of `B` flag conditions) and level, minima then maxima in groups of 16 siblings | see [`box_values`] × 2 |
//! | `FrameFlags` | `u32` per frame: `frame_flags` bits | P × 4 |
//! | `FrameTags` | `u64` tag mask per frame | P × 8 |
//! | `StopDistance` | `f32` per frame: root distance until the clip stops (+∞: never) | P × 4 |
//! | `Speed` | `f32` per frame: root speed, m/s | P × 4 |
//! | `Root` | [`RootColumn`]s: x, z, yaw, cumulative distance (clip space) | 4 × P × 4 |
//! | `Strides` | `StrideRecord` per stride (global frames) | S × 96 |
//! | `Trajectories` | per leg and frame: the 5 [`TrajectoryColumn`]s (`L·P` f32 each), then stride index `u32` and flags `u32` columns | 7 × L × P × 4 |
//! | `Poses` | per clip, at `ClipRecord::pose_offset`: rotations `i16×4` per joint and frame (`[frame][joint]`, unit quaternion × 32767) then translations `f32×3` per animated-translation joint and frame | any |
//! | `Index` | [`IndexHeader`], then `u32`/`f32` tables: dimension order (D), principal dimensions (K), rotation (K×K), multipliers (D), locality axes (3×D), box-set conditions (2×B) | 64 + 4 × (5D + K + K² + 2B) |
//! | `Slots` | frame of each slot (`u32::MAX`: padding), then slot of each frame (P each) | 2 × P × 4 |
//! | `Summaries` | `Summary` per node of every level, finest first | N × 64 |
//! | `SlotFlags`, `SlotStop`, `SlotSpeed` | `FrameFlags`, `StopDistance`, `Speed` in slot order | P × 4 |
//! | `SlotTags` | `FrameTags` in slot order | P × 8 |

use zerocopy::little_endian::{F32, I32, U32, U64};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// The 8 magic bytes that open every `.ffdb` file (PNG-style: detects text-mode mangling).
pub const MAGIC: [u8; 8] = *b"FFDB\r\n\x1a\n";
/// The format version this build writes and reads. Version 1 (before the baked search
/// index) is refused with a message to re-bake.
pub const VERSION: u32 = 2;
/// Alignment of every section.
pub const SECTION_ALIGN: usize = 64;
/// Frames per block of the search index; `padded_frames` is a multiple of it.
pub const BLOCK: usize = 16;
/// Children per node of the search index.
pub const FANOUT: usize = 16;
/// The search index's top level has at most this many nodes.
pub const MAX_ROOTS: usize = 64;
/// Levels of the search index at most (enough for 2³¹ frames).
pub const MAX_LEVELS: usize = 8;
/// Flag-condition box sets of the search index at most.
pub const MAX_BOX_SETS: usize = 64;

/// The fixed file header.
#[derive(Debug, Clone, Copy, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct Header {
    /// [`MAGIC`].
    pub magic: [u8; 8],
    /// [`VERSION`].
    pub version: U32,
    /// Size of this header in bytes (128).
    pub header_size: U32,
    /// Total file length in bytes.
    pub file_length: U64,
    /// Number of frames.
    pub frames: U64,
    /// Frames rounded up to a multiple of [`BLOCK`].
    pub padded_frames: U64,
    /// Feature dimensions.
    pub dims: U32,
    /// Clips.
    pub clips: U32,
    /// Strides.
    pub strides: U32,
    /// Legs per character.
    pub legs: U32,
    /// Entries in the section table.
    pub section_count: U32,
    /// Reserved, zero.
    pub reserved0: U32,
    /// Byte offset of the section table (after every section).
    pub table_offset: U64,
    /// xxh3-64 of the section table.
    pub table_checksum: U64,
    /// xxh3-64 of every byte after the header.
    pub body_checksum: U64,
    /// xxh3-64 of this header with this field set to zero.
    pub header_checksum: U64,
    /// Reserved, zero.
    pub reserved: [u8; 32],
}

/// Size of [`Header`].
pub const HEADER_SIZE: usize = 128;
const _: () = assert!(std::mem::size_of::<Header>() == HEADER_SIZE);

/// One entry of the section table.
#[derive(Debug, Clone, Copy, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct SectionEntry {
    /// [`SectionKind`] as a number.
    pub kind: U32,
    /// Size of one element, bytes (1 for blobs): [`SectionKind::element_size`].
    pub element_size: U32,
    /// Byte offset (a multiple of [`SECTION_ALIGN`]).
    pub offset: U64,
    /// Length in bytes.
    pub length: U64,
    /// xxh3-64 of the section's bytes.
    pub checksum: U64,
}

/// Size of [`SectionEntry`].
pub const SECTION_ENTRY_SIZE: usize = 32;
const _: () = assert!(std::mem::size_of::<SectionEntry>() == SECTION_ENTRY_SIZE);

/// What a section holds (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u32)]
pub enum SectionKind {
    /// JSON schema.
    Schema = 1,
    /// Clip records.
    Clips = 2,
    /// Feature matrix, in the index's slot order.
    Features = 3,
    /// Box bounds of the search index's nodes.
    Boxes = 4,
    /// Per-frame flags.
    FrameFlags = 5,
    /// Per-frame tag masks.
    FrameTags = 6,
    /// Per-frame distance until the clip stops.
    StopDistance = 7,
    /// Per-frame root speed.
    Speed = 8,
    /// Root motion columns.
    Root = 9,
    /// Stride records.
    Strides = 10,
    /// Per-leg per-frame trajectory columns.
    Trajectories = 11,
    /// Playback poses.
    Poses = 12,
    /// The search index's header and small tables.
    Index = 13,
    /// Slot → frame and frame → slot maps.
    Slots = 14,
    /// Filter summaries of the index's nodes.
    Summaries = 15,
    /// Frame flags in slot order.
    SlotFlags = 16,
    /// Frame tags in slot order.
    SlotTags = 17,
    /// Stop distances in slot order.
    SlotStop = 18,
    /// Speeds in slot order.
    SlotSpeed = 19,
}

/// The counts the sizes of a file's sections follow from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    /// Frames.
    pub frames: usize,
    /// Frames rounded up to a multiple of [`BLOCK`] (also the index's slots).
    pub padded: usize,
    /// Feature dimensions.
    pub dims: usize,
    /// Clips.
    pub clips: usize,
    /// Strides.
    pub strides: usize,
    /// Legs per character.
    pub legs: usize,
    /// Principal axes of the index (0: no principal-axis boxes).
    pub pca_dims: usize,
    /// Flag-condition box sets of the index.
    pub box_sets: usize,
}

impl SectionKind {
    /// Every kind, in file order.
    pub const ALL: [SectionKind; 19] = [
        SectionKind::Schema,
        SectionKind::Clips,
        SectionKind::Features,
        SectionKind::Boxes,
        SectionKind::FrameFlags,
        SectionKind::FrameTags,
        SectionKind::StopDistance,
        SectionKind::Speed,
        SectionKind::Root,
        SectionKind::Strides,
        SectionKind::Trajectories,
        SectionKind::Poses,
        SectionKind::Index,
        SectionKind::Slots,
        SectionKind::Summaries,
        SectionKind::SlotFlags,
        SectionKind::SlotTags,
        SectionKind::SlotStop,
        SectionKind::SlotSpeed,
    ];

    /// The kind with this number.
    pub fn from_u32(v: u32) -> Option<SectionKind> {
        SectionKind::ALL.into_iter().find(|k| *k as u32 == v)
    }

    /// Position in [`SectionKind::ALL`].
    pub fn index(self) -> usize {
        self as usize - 1
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            SectionKind::Schema => "schema",
            SectionKind::Clips => "clips",
            SectionKind::Features => "features",
            SectionKind::Boxes => "boxes",
            SectionKind::FrameFlags => "frame_flags",
            SectionKind::FrameTags => "frame_tags",
            SectionKind::StopDistance => "stop_distance",
            SectionKind::Speed => "speed",
            SectionKind::Root => "root",
            SectionKind::Strides => "strides",
            SectionKind::Trajectories => "trajectories",
            SectionKind::Poses => "poses",
            SectionKind::Index => "index",
            SectionKind::Slots => "slots",
            SectionKind::Summaries => "summaries",
            SectionKind::SlotFlags => "slot_flags",
            SectionKind::SlotTags => "slot_tags",
            SectionKind::SlotStop => "slot_stop",
            SectionKind::SlotSpeed => "slot_speed",
        }
    }

    /// Size of one element in bytes (1 for blobs).
    pub fn element_size(self) -> usize {
        match self {
            SectionKind::Schema | SectionKind::Poses => 1,
            SectionKind::Clips => CLIP_RECORD_SIZE,
            SectionKind::Strides => STRIDE_RECORD_SIZE,
            SectionKind::Summaries => SUMMARY_SIZE,
            SectionKind::FrameTags | SectionKind::SlotTags => 8,
            SectionKind::Boxes => 2,
            _ => 4,
        }
    }

    /// The section's length in bytes for these counts (`None` for the blobs, `Schema` and
    /// `Poses`, whose length is their own). Computed in 128 bits: counts from a damaged
    /// header cannot overflow it.
    pub fn expected_length(self, c: &Counts) -> Option<u128> {
        let [p, d, clips, s, l, k, b] = [
            c.padded, c.dims, c.clips, c.strides, c.legs, c.pca_dims, c.box_sets,
        ]
        .map(|n| n as u128);
        let len = match self {
            SectionKind::Schema | SectionKind::Poses => return None,
            SectionKind::Clips => clips * CLIP_RECORD_SIZE as u128,
            SectionKind::Features => d * p * 4,
            SectionKind::Boxes => 2 * 2 * box_values(c),
            SectionKind::FrameFlags
            | SectionKind::StopDistance
            | SectionKind::Speed
            | SectionKind::SlotFlags
            | SectionKind::SlotStop
            | SectionKind::SlotSpeed => p * 4,
            SectionKind::FrameTags | SectionKind::SlotTags => p * 8,
            SectionKind::Root => RootColumn::ALL.len() as u128 * p * 4,
            SectionKind::Strides => s * STRIDE_RECORD_SIZE as u128,
            SectionKind::Trajectories => TRAJECTORY_COLUMNS as u128 * l * p * 4,
            SectionKind::Index => INDEX_HEADER_SIZE as u128 + 4 * (5 * d + k + k * k + 2 * b),
            SectionKind::Slots => 2 * p * 4,
            SectionKind::Summaries => {
                level_nodes(c.padded).map(|n| n as u128).sum::<u128>() * SUMMARY_SIZE as u128
            }
        };
        Some(len)
    }
}

/// Nodes on each level of the search index over `padded` slots, finest first: one per
/// 16-slot block, then one per 16 nodes below, until a level has at most [`MAX_ROOTS`].
pub fn level_nodes(padded: usize) -> impl Iterator<Item = usize> {
    let mut next = Some(padded.div_ceil(BLOCK).max(1));
    std::iter::from_fn(move || {
        let n = next?;
        next = (n > MAX_ROOTS).then(|| n.div_ceil(FANOUT));
        Some(n)
    })
}

/// Half-precision values in one half (the minima, or the maxima) of the `Boxes` section:
/// per level, its nodes rounded up to whole groups of 16, times the box set's dimensions;
/// the original dimensions' set, then the principal-axis sets.
pub fn box_values(c: &Counts) -> u128 {
    let slots: u128 = level_nodes(c.padded)
        .map(|n| (n.div_ceil(FANOUT) * FANOUT) as u128)
        .sum();
    let sets = if c.pca_dims > 0 { 1 + c.box_sets } else { 0 } as u128;
    slots * (c.dims as u128 + sets * c.pca_dims as u128)
}

/// How the search index groups frames into blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Blocks of 16 consecutive frames (the database's own order).
    Temporal = 0,
    /// Blocks are the leaves of a KD-tree: frames ordered by recursive splits on the axis
    /// of largest spread, so every block holds 16 similar frames from anywhere in the
    /// database, and every node above is one subtree.
    KdTree = 1,
}

/// The fixed start of the `Index` section.
#[derive(Debug, Clone, Copy, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct IndexHeader {
    /// [`Layout`] as a number.
    pub layout: U32,
    /// Principal axes (0: no principal-axis boxes).
    pub pca_dims: U32,
    /// Flag-condition box sets (principal axes only).
    pub box_sets: U32,
    /// Levels (as [`level_nodes`] gives them).
    pub levels: U32,
    /// The largest Euclidean norm of a frame's principal dimensions, rounded up.
    pub max_norm: F32,
    /// Smallest frame coordinate on each locality axis.
    pub locality_lo: [F32; 3],
    /// One over the coordinate range on each locality axis (0: flat).
    pub locality_inv: [F32; 3],
    /// Reserved, zero.
    pub reserved: [u8; 20],
}

/// Size of [`IndexHeader`].
pub const INDEX_HEADER_SIZE: usize = 64;
const _: () = assert!(std::mem::size_of::<IndexHeader>() == INDEX_HEADER_SIZE);

/// Size of one node summary (`search::Summary`).
pub const SUMMARY_SIZE: usize = 64;

/// The columns of the `Root` section.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RootColumn {
    /// Root x, metres (clip space).
    X = 0,
    /// Root z, metres.
    Z = 1,
    /// Root yaw, radians.
    Yaw = 2,
    /// Cumulative horizontal distance travelled, metres.
    Distance = 3,
}

impl RootColumn {
    /// Every column, in order.
    pub const ALL: [RootColumn; 4] = [
        RootColumn::X,
        RootColumn::Z,
        RootColumn::Yaw,
        RootColumn::Distance,
    ];
}

/// The `f32` columns of the `Trajectories` section (per leg): the footbase relative to
/// its stride.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryColumn {
    /// Progression through the stride, 0 to 1.
    Progression = 0,
    /// Translation offset x, metres.
    OffsetX = 1,
    /// Translation offset y.
    OffsetY = 2,
    /// Translation offset z.
    OffsetZ = 3,
    /// Rotation offset (yaw), radians.
    Rotation = 4,
}

impl TrajectoryColumn {
    /// Every `f32` column, in order.
    pub const ALL: [TrajectoryColumn; 5] = [
        TrajectoryColumn::Progression,
        TrajectoryColumn::OffsetX,
        TrajectoryColumn::OffsetY,
        TrajectoryColumn::OffsetZ,
        TrajectoryColumn::Rotation,
    ];
}

/// Columns of the `Trajectories` section per leg: the [`TrajectoryColumn`]s, then
/// [`TRAJECTORY_STRIDE`] and [`TRAJECTORY_FLAGS`].
pub const TRAJECTORY_COLUMNS: usize = 7;
/// The `u32` column holding each frame's stride index.
pub const TRAJECTORY_STRIDE: usize = 5;
/// The `u32` column holding each frame's sample flags.
pub const TRAJECTORY_FLAGS: usize = 6;

/// One clip of the database.
#[derive(Debug, Clone, Copy, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct ClipRecord {
    /// First global frame.
    pub first_frame: U32,
    /// Number of frames.
    pub frames: U32,
    /// Frames per second.
    pub fps: F32,
    /// Index of its skeleton in the schema.
    pub skeleton: U32,
    /// `clip_flags` bits.
    pub flags: U32,
    /// Index of its name in the schema's clip names.
    pub name: U32,
    /// First stride (global index into `Strides`).
    pub first_stride: U32,
    /// Number of strides.
    pub strides: U32,
    /// Byte offset of its poses inside the `Poses` section.
    pub pose_offset: U64,
    /// Byte length of its poses.
    pub pose_length: U64,
    /// Tag mask of the clip.
    pub tags: U64,
    /// Reserved, zero.
    pub reserved: [u8; 8],
}

/// Size of [`ClipRecord`].
pub const CLIP_RECORD_SIZE: usize = 64;
const _: () = assert!(std::mem::size_of::<ClipRecord>() == CLIP_RECORD_SIZE);

/// Bits of [`ClipRecord::flags`].
pub mod clip_flags {
    /// The clip loops.
    pub const LOOPING: u32 = 1;
    /// The clip is the left/right mirror of another.
    pub const MIRRORED: u32 = 2;
}

/// Bits of the per-frame `FrameFlags` column.
pub mod frame_flags {
    /// A transition into this frame is allowed: some foot is planted and the frame is
    /// not in the clip's end zone.
    pub const TRANSITION_ALLOWED: u32 = 1;
    /// The frame lies in the last stretch of a one-shot clip (too close to its end to start
    /// playing from).
    pub const END_ZONE: u32 = 2;
    /// Some distance sample ran past the clip's end and was extrapolated.
    pub const DISTANCE_EXTRAPOLATED: u32 = 4;
    /// Some time sample ran past the clip's end and was extrapolated.
    pub const TIME_EXTRAPOLATED: u32 = 8;
    /// The frame belongs to a mirrored clip.
    pub const MIRRORED: u32 = 16;
    /// First bit of the per-leg planted bits: leg `i` planted is bit `PLANTED_SHIFT + i`
    /// (up to 8 legs).
    pub const PLANTED_SHIFT: u32 = 8;
    /// First bit of the per-sample extrapolation bits: distance sample `i` ran past the end
    /// is bit `SAMPLE_EXTRAPOLATED_SHIFT + i` (up to 8 samples).
    pub const SAMPLE_EXTRAPOLATED_SHIFT: u32 = 16;
    /// First bit of the per-leg late-swing bits: leg `i` in the last third of its time in
    /// the air is bit `LATE_SWING_SHIFT + i` (up to 8 legs). The runtime's transition filter
    /// keeps a foot earlier in its swing out of the last third of one (the first condition
    /// it drops after finding nothing), so the foot does not have to finish at once a swing
    /// it has barely started.
    pub const LATE_SWING_SHIFT: u32 = 24;
}

/// One stride (global frames; footsteps in clip space).
#[derive(Debug, Clone, Copy, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct StrideRecord {
    /// Leg index.
    pub foot: U32,
    /// `anim::stride::flags` bits.
    pub flags: U32,
    /// Frame of the previous footstep's stance (global; may precede the clip for wraps).
    pub start: I32,
    /// Frame of the next footstep's stance.
    pub end: I32,
    /// Previous footstep x, y, z, yaw.
    pub prev: [F32; 4],
    /// Next footstep x, y, z, yaw.
    pub next: [F32; 4],
    /// Next footstep relative to the character at the stride's end: x, y, z, yaw.
    pub end_offset: [F32; 4],
    /// Event frames (global, fractional allowed): lift, off, strike, land.
    pub events: [F32; 4],
    /// Horizontal length, metres.
    pub length: F32,
    /// Duration, seconds.
    pub duration: F32,
    /// Reserved, zero.
    pub reserved: [u8; 8],
}

/// Size of [`StrideRecord`].
pub const STRIDE_RECORD_SIZE: usize = 96;
const _: () = assert!(std::mem::size_of::<StrideRecord>() == STRIDE_RECORD_SIZE);

/// Rounds `n` up to a multiple of `to`.
pub fn align_up(n: usize, to: usize) -> usize {
    n.div_ceil(to) * to
}

/// Quantises a rotation for the `Poses` section: unit quaternion, `w ≥ 0`, each component
/// × 32767 rounded to `i16` (at most 1.5e-5 per component: about 0.006° of rotation).
pub fn quantise(q: glam::Quat) -> [i16; 4] {
    let q = q.normalize();
    let q = if q.w < 0.0 { -q } else { q };
    [q.x, q.y, q.z, q.w].map(|c| (c * 32767.0).round().clamp(-32767.0, 32767.0) as i16)
}

/// Decodes a quantised rotation (identity for the all-zero pattern).
pub fn dequantise(v: [i16; 4]) -> glam::Quat {
    let q = glam::Quat::from_xyzw(v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32);
    let n = q.length();
    if n > 0.0 { q / n } else { glam::Quat::IDENTITY }
}
