//! The motion-matching database, read-only and zero-copy: a `.ffdb` file memory-mapped (or
//! bytes in memory) with typed views of every column.
//!
//! [`Database::open`] maps the file and validates the header, section table, bounds,
//! alignment and sizes against the counts, in time independent of the number of frames.
//! [`Database::verify`] checks every checksum. The layout is documented in [`mod@format`].

pub mod format;
pub mod schema;

use std::path::Path;

use zerocopy::FromBytes;

use crate::error::{Error, Result};
use format::{
    BLOCK, CLIP_RECORD_SIZE, ClipRecord, HEADER_SIZE, Header, MAGIC, SECTION_ALIGN,
    SECTION_ENTRY_SIZE, STRIDE_RECORD_SIZE, SectionEntry, SectionKind, StrideRecord, VERSION,
    align_up,
};
pub use schema::Schema;

/// A 64-byte aligned chunk, so owned bytes have the alignment a memory map has.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(64))]
struct Line([u8; 64]);

/// Where the bytes live.
enum Storage {
    /// A read-only memory map of a file.
    Mapped(memmap2::Mmap),
    /// An owned, 64-byte aligned copy.
    Owned { lines: Vec<Line>, len: usize },
    /// Static bytes that were already aligned (e.g. `include_bytes!` into an aligned static).
    Static(&'static [u8]),
}

impl Storage {
    fn bytes(&self) -> &[u8] {
        match self {
            Storage::Mapped(m) => m,
            Storage::Owned { lines, len } => &bytemuck::cast_slice(lines)[..*len],
            Storage::Static(s) => s,
        }
    }
}

/// An open database.
pub struct Database {
    storage: Storage,
    header: Header,
    /// Byte range of each section, indexed by `SectionKind as usize - 1`.
    sections: [(usize, usize); SectionKind::ALL.len()],
    checksums: [u64; SectionKind::ALL.len()],
    schema: Schema,
    dim_spread: Vec<f32>,
}

impl std::fmt::Debug for Database {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Database")
            .field("frames", &self.frames())
            .field("dims", &self.dims())
            .field("clips", &self.clip_count())
            .finish()
    }
}

/// Three little-endian `f32` at the start of `b`.
fn read_vec3(b: &[u8]) -> glam::Vec3 {
    let f = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    glam::Vec3::new(f(0), f(4), f(8))
}

fn bad(msg: impl Into<String>) -> Error {
    Error::Database(msg.into())
}

impl Database {
    /// Memory-maps and validates a database file (a `&str`, `String`, `Path` or
    /// `PathBuf`). O(sections): the header, the section table and the schema are checked,
    /// not every byte (see [`Database::verify`]).
    ///
    /// ```
    /// use footfall::db::Database;
    ///
    /// let db = Database::open("tests/golden/tiny_v1.ffdb")?; // the tests' small database
    /// db.verify()?; // every checksum, about 1 ms per 10 MB
    /// println!("{} frames in {} clips", db.frames(), db.clip_count());
    /// # Ok::<(), footfall::Error>(())
    /// ```
    pub fn open(path: impl AsRef<Path>) -> Result<Database> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if len == 0 {
            return Err(Error::Database(format!("{}: empty file", path.display())));
        }
        // SAFETY: the mapping is read-only. Database files are immutable once written:
        // footfall writes them to a temporary name, syncs and renames them into place and
        // never modifies one in place, and users must not either while it is open (the
        // contract stated in docs/database.md). Under that contract the bytes cannot change
        // under the map, which is all memmap2 requires for `map` to be sound.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        // Name the file in the message (once: `e` already says "invalid database").
        Database::validate(Storage::Mapped(map)).map_err(|e| match e {
            Error::Database(msg) => Error::Database(format!("{}: {msg}", path.display())),
            other => other,
        })
    }

    /// Validates database bytes held in memory (downloaded, embedded); they are copied into
    /// 64-byte aligned storage.
    pub fn from_bytes(bytes: &[u8]) -> Result<Database> {
        let mut lines = vec![Line([0; 64]); bytes.len().div_ceil(64)];
        bytemuck::cast_slice_mut::<Line, u8>(&mut lines)[..bytes.len()].copy_from_slice(bytes);
        Database::validate(Storage::Owned {
            lines,
            len: bytes.len(),
        })
    }

    /// Validates static bytes without copying them when they are 64-byte aligned (copies
    /// otherwise).
    pub fn from_static(bytes: &'static [u8]) -> Result<Database> {
        if (bytes.as_ptr() as usize).is_multiple_of(SECTION_ALIGN) {
            Database::validate(Storage::Static(bytes))
        } else {
            Database::from_bytes(bytes)
        }
    }

    fn validate(storage: Storage) -> Result<Database> {
        let bytes = storage.bytes();
        if bytes.len() < HEADER_SIZE {
            return Err(bad(format!(
                "file is {} bytes, shorter than the {HEADER_SIZE}-byte header (not a footfall database, or truncated)",
                bytes.len()
            )));
        }
        let (header, _) = Header::read_from_prefix(bytes).map_err(|_| bad("unreadable header"))?;
        if header.magic != MAGIC {
            return Err(bad("not a footfall database (wrong magic bytes)"));
        }
        let version = header.version.get();
        if version != VERSION {
            return Err(bad(format!(
                "format version {version}, but this build of footfall reads version {VERSION}; re-bake the database"
            )));
        }
        let mut h = header;
        h.header_checksum = 0.into();
        if xxhash_rust::xxh3::xxh3_64(zerocopy::IntoBytes::as_bytes(&h))
            != header.header_checksum.get()
        {
            return Err(bad("header checksum mismatch (the header is damaged)"));
        }
        if header.header_size.get() as usize != HEADER_SIZE
            || header.reserved0.get() != 0
            || header.reserved.iter().any(|&b| b != 0)
        {
            return Err(bad("header has unknown fields set"));
        }
        let file_length = header.file_length.get();
        if file_length != bytes.len() as u64 {
            return Err(bad(format!(
                "file is {} bytes but its header says {file_length} (truncated or padded)",
                bytes.len()
            )));
        }
        let frames =
            usize::try_from(header.frames.get()).map_err(|_| bad("frame count too large"))?;
        let padded = usize::try_from(header.padded_frames.get())
            .map_err(|_| bad("frame count too large"))?;
        if frames == 0 || frames > u32::MAX as usize / 2 || padded != align_up(frames, BLOCK) {
            return Err(bad(format!(
                "inconsistent frame counts: {frames} frames, {padded} padded (must be {frames} rounded up to {BLOCK})"
            )));
        }
        let dims = header.dims.get() as usize;
        let legs = header.legs.get() as usize;
        let clips = header.clips.get() as usize;
        let strides = header.strides.get() as usize;
        let count = header.section_count.get() as usize;
        if dims == 0 || dims > 4096 || legs == 0 || legs > 8 || clips == 0 || count > 64 {
            return Err(bad(format!(
                "implausible counts: {dims} dimensions, {legs} legs, {clips} clips, {count} sections"
            )));
        }
        let table_offset = usize::try_from(header.table_offset.get())
            .map_err(|_| bad("section table out of bounds"))?;
        let table_end = count
            .checked_mul(SECTION_ENTRY_SIZE)
            .and_then(|n| n.checked_add(table_offset))
            .filter(|&e| e <= bytes.len() && table_offset >= HEADER_SIZE)
            .ok_or_else(|| bad("section table out of bounds"))?;
        let table = &bytes[table_offset..table_end];
        if xxhash_rust::xxh3::xxh3_64(table) != header.table_checksum.get() {
            return Err(bad(
                "section table checksum mismatch (the table is damaged)",
            ));
        }
        let entries =
            <[SectionEntry]>::ref_from_bytes(table).map_err(|_| bad("unreadable section table"))?;
        let mut sections = [(usize::MAX, 0usize); SectionKind::ALL.len()];
        let mut checksums = [0u64; SectionKind::ALL.len()];
        let mut previous_end = table_end;
        for e in entries {
            let kind = SectionKind::from_u32(e.kind.get())
                .ok_or_else(|| bad(format!("unknown section kind {}", e.kind.get())))?;
            let slot = kind as usize - 1;
            if sections[slot].0 != usize::MAX {
                return Err(bad(format!("section `{}` appears twice", kind.name())));
            }
            let offset =
                usize::try_from(e.offset.get()).map_err(|_| bad("section offset too large"))?;
            let length =
                usize::try_from(e.length.get()).map_err(|_| bad("section length too large"))?;
            let end = offset
                .checked_add(length)
                .filter(|&end| end <= bytes.len())
                .ok_or_else(|| {
                    bad(format!(
                        "section `{}` runs past the end of the file",
                        kind.name()
                    ))
                })?;
            if !offset.is_multiple_of(SECTION_ALIGN) || offset < previous_end {
                return Err(bad(format!(
                    "section `{}` at byte {offset} is misaligned or overlaps the one before",
                    kind.name()
                )));
            }
            previous_end = end;
            let expected_element = match kind {
                SectionKind::Schema | SectionKind::Poses => 1,
                SectionKind::Clips => CLIP_RECORD_SIZE,
                SectionKind::Strides => STRIDE_RECORD_SIZE,
                SectionKind::FrameTags => 8,
                _ => 4,
            };
            if e.element_size.get() as usize != expected_element {
                return Err(bad(format!(
                    "section `{}` has element size {}",
                    kind.name(),
                    e.element_size.get()
                )));
            }
            let blocks = padded / BLOCK;
            // Checked: on 32-bit targets these products can overflow, and a wrapped (or
            // skipped) size check would let views index past a short section.
            let product = |factors: &[usize]| {
                factors
                    .iter()
                    .try_fold(1usize, |n, &f| n.checked_mul(f))
                    .ok_or_else(|| {
                        bad(format!(
                            "section `{}`: its counts say more bytes than can be addressed",
                            kind.name()
                        ))
                    })
            };
            let expected_length = match kind {
                SectionKind::Schema | SectionKind::Poses => None,
                SectionKind::Clips => Some(product(&[clips, CLIP_RECORD_SIZE])?),
                SectionKind::Features => Some(product(&[dims, padded, 4])?),
                SectionKind::Bounds => Some(product(&[2, dims, blocks, 4])?),
                SectionKind::FrameFlags | SectionKind::StopDistance | SectionKind::Speed => {
                    Some(product(&[padded, 4])?)
                }
                SectionKind::FrameTags => Some(product(&[padded, 8])?),
                SectionKind::Root => Some(product(&[4, padded, 4])?),
                SectionKind::Strides => Some(product(&[strides, STRIDE_RECORD_SIZE])?),
                SectionKind::Trajectories => Some(product(&[7, legs, padded, 4])?),
            };
            if let Some(want) = expected_length
                && want != length
            {
                return Err(bad(format!(
                    "section `{}` is {length} bytes, its counts say {want}",
                    kind.name()
                )));
            }
            sections[slot] = (offset, length);
            checksums[slot] = e.checksum.get();
        }
        if let Some(missing) = SectionKind::ALL
            .iter()
            .find(|k| sections[**k as usize - 1].0 == usize::MAX)
        {
            return Err(bad(format!("section `{}` is missing", missing.name())));
        }
        let (so, sl) = sections[SectionKind::Schema as usize - 1];
        let schema: Schema = serde_json::from_slice(&bytes[so..so + sl])
            .map_err(|e| bad(format!("schema is not valid: {e}")))?;
        if schema.columns.len() != dims
            || schema.mean.len() != dims
            || schema.legs.len() != legs
            || schema.clip_names.len() != clips
            || schema
                .groups
                .iter()
                .any(|g| g.start > g.end || g.end > dims)
            || schema.skeletons.is_empty()
        {
            return Err(bad("schema does not match the header's counts"));
        }
        let mut dim_spread = vec![1.0f32; dims];
        for g in &schema.groups {
            for v in &mut dim_spread[g.start..g.end] {
                *v = g.folded_weight;
            }
        }
        let db = Database {
            storage,
            header,
            sections,
            checksums,
            schema,
            dim_spread,
        };
        db.validate_clips()?;
        Ok(db)
    }

    /// Clip records must tile the frames in order and point inside the other sections.
    fn validate_clips(&self) -> Result<()> {
        let mut next_frame = 0u64;
        let mut next_stride = 0u64;
        let pose_len = self.section(SectionKind::Poses).len() as u64;
        for (i, c) in self.clips().iter().enumerate() {
            let skeleton = self
                .schema
                .skeletons
                .get(c.skeleton.get() as usize)
                .ok_or_else(|| bad(format!("clip {i} names a missing skeleton")))?;
            if c.first_frame.get() as u64 != next_frame || c.frames.get() == 0 {
                return Err(bad(format!(
                    "clip {i} does not start where the previous one ends"
                )));
            }
            if c.first_stride.get() as u64 != next_stride
                || c.name.get() as usize >= self.schema.clip_names.len()
            {
                return Err(bad(format!(
                    "clip {i} has inconsistent stride or name indices"
                )));
            }
            let want = c.frames.get() as u64 * skeleton.pose_bytes_per_frame() as u64;
            let (po, pl) = (c.pose_offset.get(), c.pose_length.get());
            if pl < want || po.checked_add(pl).is_none_or(|e| e > pose_len) || !po.is_multiple_of(8)
            {
                return Err(bad(format!("clip {i}: poses out of bounds")));
            }
            if !(c.fps.get().is_finite() && c.fps.get() > 0.0) {
                return Err(bad(format!("clip {i}: frame rate {}", c.fps.get())));
            }
            next_frame += c.frames.get() as u64;
            next_stride += c.strides.get() as u64;
        }
        if next_frame != self.header.frames.get() || next_stride != self.header.strides.get() as u64
        {
            return Err(bad(
                "clips do not add up to the header's frame and stride counts",
            ));
        }
        Ok(())
    }

    /// Checks the checksum of every section and of the whole file body.
    pub fn verify(&self) -> Result<()> {
        let bytes = self.storage.bytes();
        if xxhash_rust::xxh3::xxh3_64(&bytes[HEADER_SIZE..]) != self.header.body_checksum.get() {
            // Find the section to name it.
            for k in SectionKind::ALL {
                if xxhash_rust::xxh3::xxh3_64(self.section(k)) != self.checksums[k as usize - 1] {
                    return Err(bad(format!(
                        "section `{}` is damaged (checksum mismatch)",
                        k.name()
                    )));
                }
            }
            return Err(bad(
                "file body checksum mismatch (padding between sections is damaged)",
            ));
        }
        Ok(())
    }

    fn section(&self, kind: SectionKind) -> &[u8] {
        let (o, l) = self.sections[kind as usize - 1];
        &self.storage.bytes()[o..o + l]
    }

    fn cast<T: bytemuck::Pod>(&self, kind: SectionKind) -> &[T] {
        // Sections are 64-byte aligned in storage that is 64-byte aligned, and their lengths
        // were checked against the element size at open.
        bytemuck::try_cast_slice(self.section(kind)).expect("validated at open")
    }

    /// Per dimension, the group weight folded into the stored features: their typical
    /// spread (features are normalised per group, then weighted).
    pub fn dim_spread(&self) -> &[f32] {
        &self.dim_spread
    }

    /// The schema.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.header.frames.get() as usize
    }

    /// Frames rounded up to a multiple of 16: the length of every column.
    pub fn padded_frames(&self) -> usize {
        self.header.padded_frames.get() as usize
    }

    /// Feature dimensions.
    pub fn dims(&self) -> usize {
        self.header.dims.get() as usize
    }

    /// Legs per character.
    pub fn legs(&self) -> usize {
        self.header.legs.get() as usize
    }

    /// Number of clips.
    pub fn clip_count(&self) -> usize {
        self.header.clips.get() as usize
    }

    /// File size in bytes.
    pub fn byte_len(&self) -> usize {
        self.storage.bytes().len()
    }

    /// Size of every section, in file order.
    pub fn section_sizes(&self) -> Vec<(SectionKind, usize)> {
        SectionKind::ALL
            .iter()
            .map(|&k| (k, self.sections[k as usize - 1].1))
            .collect()
    }

    /// The whole feature matrix, column-major (`dims × padded_frames`): normalised, with the
    /// group weights folded in.
    pub fn features(&self) -> &[f32] {
        self.cast(SectionKind::Features)
    }

    /// One feature dimension over all frames (padded).
    pub fn feature_column(&self, d: usize) -> &[f32] {
        &self.features()[d * self.padded_frames()..(d + 1) * self.padded_frames()]
    }

    /// Block minimum of dimension `d` per 16-frame block.
    pub fn bounds_min(&self, d: usize) -> &[f32] {
        let b = self.padded_frames() / BLOCK;
        &self.cast::<f32>(SectionKind::Bounds)[d * b..(d + 1) * b]
    }

    /// Block maximum of dimension `d` per 16-frame block.
    pub fn bounds_max(&self, d: usize) -> &[f32] {
        let b = self.padded_frames() / BLOCK;
        let dims = self.dims();
        &self.cast::<f32>(SectionKind::Bounds)[(dims + d) * b..(dims + d + 1) * b]
    }

    /// `format::frame_flags` bits per frame (padded with 0).
    pub fn frame_flags(&self) -> &[u32] {
        self.cast(SectionKind::FrameFlags)
    }

    /// Tag mask per frame (bit `i` = `schema().tags[i]`).
    pub fn frame_tags(&self) -> &[u64] {
        self.cast(SectionKind::FrameTags)
    }

    /// Root distance until the clip stops, per frame (+∞: never).
    pub fn stop_distance(&self) -> &[f32] {
        self.cast(SectionKind::StopDistance)
    }

    /// Root speed per frame, m/s.
    pub fn speed(&self) -> &[f32] {
        self.cast(SectionKind::Speed)
    }

    /// Root column `c`: 0 x, 1 z, 2 yaw, 3 cumulative distance (clip space).
    pub fn root_column(&self, c: usize) -> &[f32] {
        let p = self.padded_frames();
        &self.cast::<f32>(SectionKind::Root)[c * p..(c + 1) * p]
    }

    /// Clip records.
    pub fn clips(&self) -> &[ClipRecord] {
        <[ClipRecord]>::ref_from_bytes(self.section(SectionKind::Clips)).expect("validated at open")
    }

    /// Stride records.
    pub fn strides(&self) -> &[StrideRecord] {
        <[StrideRecord]>::ref_from_bytes(self.section(SectionKind::Strides))
            .expect("validated at open")
    }

    /// Trajectory column `c` of leg `leg` (0 progression, 1-3 offset x y z, 4 rotation offset).
    pub fn trajectory_column(&self, c: usize, leg: usize) -> &[f32] {
        assert!(c < 5 && leg < self.legs(), "no such trajectory column");
        let p = self.padded_frames();
        let at = (c * self.legs() + leg) * p;
        &self.cast::<f32>(SectionKind::Trajectories)[at..at + p]
    }

    /// Stride index per frame of leg `leg`.
    pub fn trajectory_strides(&self, leg: usize) -> &[u32] {
        let p = self.padded_frames();
        let at = (5 * self.legs() + leg) * p;
        &self.cast::<u32>(SectionKind::Trajectories)[at..at + p]
    }

    /// Sample flags per frame of leg `leg`.
    pub fn trajectory_flags(&self, leg: usize) -> &[u32] {
        let p = self.padded_frames();
        let at = (6 * self.legs() + leg) * p;
        &self.cast::<u32>(SectionKind::Trajectories)[at..at + p]
    }

    /// The clip holding global `frame` and the frame's index within it.
    pub fn clip_of_frame(&self, frame: usize) -> Option<(usize, usize)> {
        let clips = self.clips();
        let i = clips.partition_point(|c| c.first_frame.get() as usize <= frame);
        let c = clips.get(i.checked_sub(1)?)?;
        let local = frame - c.first_frame.get() as usize;
        (local < c.frames.get() as usize).then_some((i - 1, local))
    }

    /// Decodes the local pose of `frame` of clip `clip` into `rotations` and `translations`
    /// (one per joint of its skeleton; un-animated translations are the rest offsets).
    pub fn pose(
        &self,
        clip: usize,
        frame: usize,
        rotations: &mut [glam::Quat],
        translations: &mut [glam::Vec3],
    ) -> Result<()> {
        let c = self
            .clips()
            .get(clip)
            .ok_or_else(|| Error::InvalidArgument(format!("no clip {clip}")))?;
        let skel = &self.schema.skeletons[c.skeleton.get() as usize];
        let joints = skel.joints.len();
        let frames = c.frames.get() as usize;
        if frame >= frames || rotations.len() < joints || translations.len() < joints {
            return Err(Error::InvalidArgument(format!(
                "pose: frame {frame} of {frames}, buffers for {} joints of {joints}",
                rotations.len().min(translations.len())
            )));
        }
        let data = &self.section(SectionKind::Poses)[c.pose_offset.get() as usize..]
            [..c.pose_length.get() as usize];
        let rot = &data[frame * joints * 8..(frame + 1) * joints * 8];
        for (j, r) in rot.chunks_exact(8).enumerate() {
            let v = [0, 2, 4, 6].map(|k| i16::from_le_bytes([r[k], r[k + 1]]));
            rotations[j] = format::dequantise(v);
            translations[j] = glam::Vec3::from(skel.joints[j].offset);
        }
        let count = skel.translated_joints().count();
        let base = frames * joints * 8 + frame * count * 12;
        for (k, j) in skel.translated_joints().enumerate() {
            translations[j] = read_vec3(&data[base + k * 12..]);
        }
        Ok(())
    }

    /// Every animated joint translation of `clip` (the joints whose translation its
    /// skeleton animates, `SkeletonInfo::translated_joints`), frame by frame: what
    /// [`Database::pose`] puts in those joints, without decoding the rotations.
    pub fn animated_translations(
        &self,
        clip: usize,
    ) -> Result<impl Iterator<Item = glam::Vec3> + '_> {
        let c = self
            .clips()
            .get(clip)
            .ok_or_else(|| Error::InvalidArgument(format!("no clip {clip}")))?;
        let skel = &self.schema.skeletons[c.skeleton.get() as usize];
        let (joints, frames) = (skel.joints.len(), c.frames.get() as usize);
        let count = skel.translated_joints().count();
        let data = &self.section(SectionKind::Poses)[c.pose_offset.get() as usize..]
            [..c.pose_length.get() as usize];
        let block = &data[frames * joints * 8..][..frames * count * 12];
        Ok(block.chunks_exact(12).map(read_vec3))
    }
}
