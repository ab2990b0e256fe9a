//! The motion-matching database, read-only and zero-copy: a `.ffdb` file memory-mapped (or
//! bytes in memory) with typed views of every column.
//!
//! [`Database::open`] maps the file and validates the header, section table, bounds,
//! alignment and sizes against the counts, in time independent of the number of frames.
//! [`Database::verify`] checks every checksum. The layout is documented in [`mod@format`].

pub mod format;
pub mod schema;
pub mod write;

#[cfg(target_endian = "big")]
compile_error!(
    "footfall databases are little-endian and read in place: big-endian targets are not supported"
);

use std::path::Path;

use zerocopy::FromBytes;

use crate::error::{Error, Result};
use format::{
    BLOCK, ClipRecord, Counts, HEADER_SIZE, Header, INDEX_HEADER_SIZE, IndexHeader, Layout, MAGIC,
    MAX_BOX_SETS, RootColumn, SECTION_ALIGN, SECTION_ENTRY_SIZE, SectionEntry, SectionKind,
    StrideRecord, TRAJECTORY_FLAGS, TRAJECTORY_STRIDE, TrajectoryColumn, VERSION, align_up,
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
    /// Byte range of each section, indexed by [`SectionKind::index`].
    sections: [(usize, usize); SectionKind::ALL.len()],
    checksums: [u64; SectionKind::ALL.len()],
    schema: Schema,
    dim_spread: Vec<f32>,
    index: IndexInfo,
}

/// The features of a database, frame by frame: the feature matrix is stored in the search
/// index's slot order, block-major ([`SearchIndex::features`](crate::search::SearchIndex::features)),
/// and this reads one frame's values through the frame → slot map.
#[derive(Debug, Clone, Copy)]
pub struct FeatureView<'a> {
    values: &'a [f32],
    frame_slot: &'a [u32],
    position: &'a [u32],
}

impl FeatureView<'_> {
    /// Dimension `d` of `frame` (NaN out of range).
    #[inline]
    pub fn get(&self, frame: usize, d: usize) -> f32 {
        let (Some(&slot), Some(&p)) = (self.frame_slot.get(frame), self.position.get(d)) else {
            return f32::NAN;
        };
        let (slot, dims) = (slot as usize, self.position.len());
        let at = ((slot / BLOCK) * dims + p as usize) * BLOCK + slot % BLOCK;
        self.values.get(at).copied().unwrap_or(f32::NAN)
    }

    /// Every dimension of `frame` into `out` (at most `out.len()`; NaN out of range).
    #[inline]
    pub fn row(&self, frame: usize, out: &mut [f32]) {
        for (d, v) in out.iter_mut().enumerate().take(self.position.len()) {
            *v = self.get(frame, d);
        }
    }
}

/// What `open` reads from the `Index` section: the shape of the baked search index
/// (everything else is read in place, see [`crate::search::SearchIndex`]).
#[derive(Debug, Clone)]
pub(crate) struct IndexInfo {
    pub layout: Layout,
    pub pca_dims: usize,
    pub box_sets: usize,
    /// Nodes per level, finest first.
    pub nodes: Vec<usize>,
    /// First summary of each level in the `Summaries` section.
    pub summary_start: Vec<usize>,
    /// Per box set (original dimensions, then principal axes over all frames, then one per
    /// condition) and level: the first minimum in the `Boxes` section; the level's maxima
    /// follow its minima.
    pub box_start: Vec<Vec<usize>>,
    /// Position of each database dimension in the index's dimension order.
    pub dim_position: Vec<u32>,
    pub max_norm: f32,
    pub locality_lo: [f32; 3],
    pub locality_inv: [f32; 3],
}

/// Word offsets of the `Index` section's tables (after its header).
#[derive(Debug, Clone, Copy)]
pub(crate) struct IndexTables {
    pub dim_order: usize,
    pub pca_dims: usize,
    pub rotation: usize,
    pub multipliers: usize,
    pub locality: usize,
    pub conditions: usize,
    pub end: usize,
}

impl IndexTables {
    /// The tables' layout for `dims` dimensions, `k` principal axes and `sets` conditions.
    pub fn new(dims: usize, k: usize, sets: usize) -> IndexTables {
        let dim_order = INDEX_HEADER_SIZE / 4;
        let pca_dims = dim_order + dims;
        let rotation = pca_dims + k;
        let multipliers = rotation + k * k;
        let locality = multipliers + dims;
        let conditions = locality + 3 * dims;
        IndexTables {
            dim_order,
            pca_dims,
            rotation,
            multipliers,
            locality,
            conditions,
            end: conditions + 2 * sets,
        }
    }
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

/// Reads and checks the `Index` section's header and tables: in time independent of the
/// number of frames (what the search reads per node is checked by the section sizes; the
/// tables it indexes other arrays with are checked here).
fn index_info(h: &IndexHeader, section: &[u8], c: &Counts) -> Result<IndexInfo> {
    let bad_index = |what: &str| bad(format!("search index: {what}"));
    let layout = match h.layout.get() {
        0 => Layout::Temporal,
        1 => Layout::KdTree,
        n => return Err(bad_index(&format!("unknown layout {n}"))),
    };
    let nodes: Vec<usize> = format::level_nodes(c.padded).collect();
    if h.levels.get() as usize != nodes.len() || h.reserved.iter().any(|&b| b != 0) {
        return Err(bad_index("header does not match the frame count"));
    }
    let words: &[u32] = bytemuck::try_cast_slice(section).map_err(|_| bad_index("unaligned"))?;
    let t = IndexTables::new(c.dims, c.pca_dims, c.box_sets);
    let dim_order = &words[t.dim_order..t.pca_dims];
    let mut dim_position = vec![u32::MAX; c.dims];
    for (p, &d) in dim_order.iter().enumerate() {
        match dim_position.get_mut(d as usize) {
            Some(slot) if *slot == u32::MAX => *slot = p as u32,
            _ => return Err(bad_index("dimension order is not a permutation")),
        }
    }
    let pca_dims = &words[t.pca_dims..t.rotation];
    if pca_dims.windows(2).any(|w| w[0] >= w[1]) || pca_dims.iter().any(|&d| d as usize >= c.dims) {
        return Err(bad_index("principal dimensions out of order or range"));
    }
    let floats = |r: std::ops::Range<usize>| words[r].iter().map(|&w| f32::from_bits(w));
    if floats(t.multipliers..t.locality).any(|m| !(m.is_finite() && m >= 0.0))
        || floats(t.rotation..t.multipliers)
            .chain(floats(t.locality..t.conditions))
            .any(|x| !x.is_finite())
    {
        return Err(bad_index("multipliers or axes not finite"));
    }
    let max_norm = h.max_norm.get();
    let locality_lo = h.locality_lo.map(|x| x.get());
    let locality_inv = h.locality_inv.map(|x| x.get());
    if !(max_norm.is_finite() && max_norm >= 0.0)
        || locality_lo
            .iter()
            .chain(&locality_inv)
            .any(|x| !x.is_finite())
    {
        return Err(bad_index("norm or locality range not finite"));
    }
    let mut summary_start = Vec::with_capacity(nodes.len());
    let mut at = 0;
    for &n in &nodes {
        summary_start.push(at);
        at += n;
    }
    let set_dims = std::iter::once(c.dims).chain(std::iter::repeat_n(
        c.pca_dims,
        if c.pca_dims > 0 { 1 + c.box_sets } else { 0 },
    ));
    let mut at = 0;
    let box_start = set_dims
        .map(|dims| {
            nodes
                .iter()
                .map(|&n| {
                    let start = at;
                    at += 2 * n.div_ceil(format::FANOUT) * format::FANOUT * dims;
                    start
                })
                .collect()
        })
        .collect();
    Ok(IndexInfo {
        layout,
        pca_dims: c.pca_dims,
        box_sets: c.box_sets,
        nodes,
        summary_start,
        box_start,
        dim_position,
        max_norm,
        locality_lo,
        locality_inv,
    })
}

impl Database {
    /// Memory-maps and validates a database file (a `&str`, `String`, `Path` or
    /// `PathBuf`). O(sections): the header, the section table and the schema are checked,
    /// not every byte (see [`Database::verify`]).
    ///
    /// ```
    /// use footfall::db::Database;
    ///
    /// let db = Database::open("tests/golden/tiny_v2.ffdb")?; // the tests' small database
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
        if version == 1 {
            return Err(bad(
                "format version 1, written before the search index was baked into the file; \
                 re-bake it with this footfall (`footfall bake`)",
            ));
        }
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
        let mut previous_end = HEADER_SIZE;
        for e in entries {
            let kind = SectionKind::from_u32(e.kind.get())
                .ok_or_else(|| bad(format!("unknown section kind {}", e.kind.get())))?;
            if sections[kind.index()].0 != usize::MAX {
                return Err(bad(format!("section `{}` appears twice", kind.name())));
            }
            let offset =
                usize::try_from(e.offset.get()).map_err(|_| bad("section offset too large"))?;
            let length =
                usize::try_from(e.length.get()).map_err(|_| bad("section length too large"))?;
            let end = offset
                .checked_add(length)
                .filter(|&end| end <= table_offset)
                .ok_or_else(|| {
                    bad(format!(
                        "section `{}` runs into the section table or past the end of the file",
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
            if e.element_size.get() as usize != kind.element_size() {
                return Err(bad(format!(
                    "section `{}` has element size {}",
                    kind.name(),
                    e.element_size.get()
                )));
            }
            sections[kind.index()] = (offset, length);
            checksums[kind.index()] = e.checksum.get();
        }
        if let Some(missing) = SectionKind::ALL
            .iter()
            .find(|k| sections[k.index()].0 == usize::MAX)
        {
            return Err(bad(format!("section `{}` is missing", missing.name())));
        }
        let check_lengths = |counts: &Counts, kinds: &mut dyn Iterator<Item = SectionKind>| {
            for kind in kinds {
                let length = sections[kind.index()].1;
                if let Some(want) = kind.expected_length(counts)
                    && want != length as u128
                {
                    return Err(bad(format!(
                        "section `{}` is {length} bytes, its counts say {want}",
                        kind.name()
                    )));
                }
            }
            Ok(())
        };
        let mut counts = Counts {
            frames,
            padded,
            dims,
            clips,
            strides,
            legs,
            pca_dims: 0,
            box_sets: 0,
        };
        // The sizes that follow from the header alone, then those that follow from the
        // index's own header too.
        let by_index = [SectionKind::Index, SectionKind::Boxes];
        check_lengths(
            &counts,
            &mut SectionKind::ALL
                .into_iter()
                .filter(|k| !by_index.contains(k)),
        )?;
        let (io, il) = sections[SectionKind::Index.index()];
        let (index_header, _) = IndexHeader::read_from_prefix(&bytes[io..io + il])
            .map_err(|_| bad("section `index` is shorter than its header"))?;
        counts.pca_dims = index_header.pca_dims.get() as usize;
        counts.box_sets = index_header.box_sets.get() as usize;
        if counts.pca_dims > dims
            || counts.box_sets > MAX_BOX_SETS
            || (counts.pca_dims == 0 && counts.box_sets > 0)
        {
            return Err(bad(format!(
                "search index: {} principal axes of {dims} dimensions, {} box sets",
                counts.pca_dims, counts.box_sets
            )));
        }
        check_lengths(&counts, &mut by_index.into_iter())?;
        let (so, sl) = sections[SectionKind::Schema.index()];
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
        let dim_spread = schema.dim_spread();
        let index = index_info(&index_header, &bytes[io..io + il], &counts)?;
        let db = Database {
            storage,
            header,
            sections,
            checksums,
            schema,
            dim_spread,
            index,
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
                if xxhash_rust::xxh3::xxh3_64(self.section(k)) != self.checksums[k.index()] {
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

    /// The bytes of a section (see [`mod@format`] for what each holds).
    pub fn section(&self, kind: SectionKind) -> &[u8] {
        let (o, l) = self.sections[kind.index()];
        &self.storage.bytes()[o..o + l]
    }

    pub(crate) fn cast<T: bytemuck::Pod>(&self, kind: SectionKind) -> &[T] {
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

    /// The whole file's bytes (as mapped or held).
    pub fn bytes(&self) -> &[u8] {
        self.storage.bytes()
    }

    /// File size in bytes.
    pub fn byte_len(&self) -> usize {
        self.storage.bytes().len()
    }

    /// Size of every section, by kind.
    pub fn section_sizes(&self) -> Vec<(SectionKind, usize)> {
        SectionKind::ALL
            .iter()
            .map(|&k| (k, self.sections[k.index()].1))
            .collect()
    }

    /// Every section and its bytes, in file order (with [`Database::counts`], what
    /// [`write::assemble`] takes to write the file again).
    pub fn sections(&self) -> Vec<(SectionKind, &[u8])> {
        let mut kinds = SectionKind::ALL;
        kinds.sort_by_key(|k| self.sections[k.index()].0);
        kinds.iter().map(|&k| (k, self.section(k))).collect()
    }

    /// The counts the file's section sizes follow from.
    pub fn counts(&self) -> Counts {
        Counts {
            frames: self.frames(),
            padded: self.padded_frames(),
            dims: self.dims(),
            clips: self.clip_count(),
            strides: self.header.strides.get() as usize,
            legs: self.legs(),
            pca_dims: self.index.pca_dims,
            box_sets: self.index.box_sets,
        }
    }

    /// The baked search index, read in place.
    pub fn index(&self) -> crate::search::SearchIndex<'_> {
        crate::search::SearchIndex::of(self)
    }

    pub(crate) fn index_info(&self) -> &IndexInfo {
        &self.index
    }

    /// The stored (normalised, weighted) features, frame by frame (read through the
    /// search index's slot order: [`FeatureView`]).
    #[inline]
    pub fn features(&self) -> FeatureView<'_> {
        let slots: &[u32] = self.cast(SectionKind::Slots);
        FeatureView {
            values: self.cast(SectionKind::Features),
            frame_slot: &slots[self.padded_frames()..],
            position: &self.index.dim_position,
        }
    }

    /// The stored (normalised, weighted) value of feature dimension `d` of `frame`; NaN for
    /// a frame or dimension out of range (see [`Database::features`] to read many).
    #[inline]
    pub fn feature(&self, frame: usize, d: usize) -> f32 {
        self.features().get(frame, d)
    }

    /// Every feature of `frame` into `out` (`dims` values; NaN for a frame out of range).
    pub fn frame_features(&self, frame: usize, out: &mut [f32]) {
        self.features().row(frame, out)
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

    /// A root motion column (clip space).
    pub fn root_column(&self, c: RootColumn) -> &[f32] {
        let p = self.padded_frames();
        &self.cast::<f32>(SectionKind::Root)[c as usize * p..(c as usize + 1) * p]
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

    /// A trajectory column of leg `leg` (panics for a leg out of range).
    pub fn trajectory_column(&self, c: TrajectoryColumn, leg: usize) -> &[f32] {
        self.trajectory_words(c as usize, leg)
    }

    /// Stride index per frame of leg `leg`.
    pub fn trajectory_strides(&self, leg: usize) -> &[u32] {
        self.trajectory_words(TRAJECTORY_STRIDE, leg)
    }

    /// Sample flags per frame of leg `leg`.
    pub fn trajectory_flags(&self, leg: usize) -> &[u32] {
        self.trajectory_words(TRAJECTORY_FLAGS, leg)
    }

    fn trajectory_words<T: bytemuck::Pod>(&self, column: usize, leg: usize) -> &[T] {
        assert!(leg < self.legs(), "leg {leg} of {}", self.legs());
        let p = self.padded_frames();
        let at = (column * self.legs() + leg) * p;
        &self.cast::<T>(SectionKind::Trajectories)[at..at + p]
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
            let at = |k: usize| i16::from_le_bytes([r[k], r[k + 1]]);
            rotations[j] = format::dequantise([at(0), at(2), at(4), at(6)]);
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
