//! The `.ffdb` file layout.
//!
//! ```text
//!  offset 0      ┌──────────────────────────────────────────────┐
//!                │ Header (128 bytes, little-endian)            │ magic "FFDB\r\n\x1a\n", version,
//!                │                                              │ counts, table offset, checksums
//!  128           ├──────────────────────────────────────────────┤
//!                │ Section table: section_count × 32 bytes      │ kind, element size, offset,
//!                │                                              │ length, xxh3-64 of the bytes
//!                ├──────────── zero padding to 64 ──────────────┤
//!                │ Section 0 (64-byte aligned)                  │
//!                ├──────────── zero padding to 64 ──────────────┤
//!                │ Section 1 ...                                │
//!                └──────────────────────────────────────────────┘
//! ```
//!
//! * Every section starts at a multiple of 64 bytes, so a memory map (page aligned) or an
//!   aligned buffer gives every column its natural alignment and cache-line alignment.
//! * Column sections hold one value per frame (`frames` values, then zero padding up to
//!   `padded_frames`, a multiple of 16), so the search streams whole SIMD lanes.
//! * The header carries an xxh3-64 of itself (with that field zeroed) and of the section
//!   table: `open` checks both, and every section's bounds, alignment and size against the
//!   counts, in time independent of the number of frames. `verify` checks the checksum of
//!   every section and of the whole file, so any changed byte is found.
//!
//! Sections (`SectionKind`), `F` = frames, `P` = padded frames, `D` = feature dimensions,
//! `L` = legs per character, `S` = strides, `C` = clips:
//!
//! | kind | contents | size |
//! |---|---|---|
//! | `Schema` | JSON: feature names, groups, normalisation, weights, sample distances and times, tags, skeletons and rigs | any |
//! | `Clips` | `ClipRecord` per clip | C × 64 |
//! | `Features` | feature matrix, column-major: dimension d at `d·P` (normalised, weights folded in) | D × P × 4 |
//! | `Bounds` | search index: per 16-frame block and dimension the min and max, `[d][block]` | 2 × D × P/16 × 4 |
//! | `FrameFlags` | `u32` per frame: `frame_flags` bits | P × 4 |
//! | `FrameTags` | `u64` tag mask per frame | P × 8 |
//! | `StopDistance` | `f32` per frame: root distance until the clip stops (+∞: never) | P × 4 |
//! | `Speed` | `f32` per frame: root speed, m/s | P × 4 |
//! | `Root` | 4 columns: x, z, yaw, cumulative distance (clip space) | 4 × P × 4 |
//! | `Strides` | `StrideRecord` per stride (global frames) | S × 96 |
//! | `Trajectories` | per leg and frame: progression, offset x, y, z, rotation offset (5 columns of `L·P` f32), then stride index `u32` and flags `u32` columns | 7 × L × P × 4 |
//! | `Poses` | per clip, at `ClipRecord::pose_offset`: rotations `i16×4` per joint and frame (`[frame][joint]`, unit quaternion × 32767) then translations `f32×3` per animated-translation joint and frame | any |

use zerocopy::little_endian::{F32, I32, U32, U64};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// The 8 magic bytes that open every `.ffdb` file (PNG-style: detects text-mode mangling).
pub const MAGIC: [u8; 8] = *b"FFDB\r\n\x1a\n";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// Alignment of every section.
pub const SECTION_ALIGN: usize = 64;
/// Frames per block of the `Bounds` index; `padded_frames` is a multiple of it.
pub const BLOCK: usize = 16;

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
    /// Byte offset of the section table.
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
    /// Size of one element, bytes (1 for blobs).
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
    /// Feature matrix.
    Features = 3,
    /// Block bounds of the features.
    Bounds = 4,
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
}

impl SectionKind {
    /// Every kind, in file order.
    pub const ALL: [SectionKind; 12] = [
        SectionKind::Schema,
        SectionKind::Clips,
        SectionKind::Features,
        SectionKind::Bounds,
        SectionKind::FrameFlags,
        SectionKind::FrameTags,
        SectionKind::StopDistance,
        SectionKind::Speed,
        SectionKind::Root,
        SectionKind::Strides,
        SectionKind::Trajectories,
        SectionKind::Poses,
    ];

    /// The kind with this number.
    pub fn from_u32(v: u32) -> Option<SectionKind> {
        SectionKind::ALL.into_iter().find(|k| *k as u32 == v)
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            SectionKind::Schema => "schema",
            SectionKind::Clips => "clips",
            SectionKind::Features => "features",
            SectionKind::Bounds => "bounds",
            SectionKind::FrameFlags => "frame_flags",
            SectionKind::FrameTags => "frame_tags",
            SectionKind::StopDistance => "stop_distance",
            SectionKind::Speed => "speed",
            SectionKind::Root => "root",
            SectionKind::Strides => "strides",
            SectionKind::Trajectories => "trajectories",
            SectionKind::Poses => "poses",
        }
    }
}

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
