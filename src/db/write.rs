//! Writing `.ffdb` files: sections are streamed out as they are made (each 64-byte
//! aligned, hashed on the way), then the section table and, last, the header.
//!
//! ```
//! use footfall::db::format::{Counts, SectionKind};
//! use footfall::db::write::DatabaseWriter;
//!
//! let counts = Counts { frames: 1, padded: 16, dims: 1, clips: 1, strides: 0, legs: 1, pca_dims: 0, box_sets: 0 };
//! let mut w = DatabaseWriter::new(std::io::Cursor::new(Vec::new()), counts)?;
//! w.section(SectionKind::Schema, b"{}")?;
//! w.begin(SectionKind::Poses)?; // a section written in pieces
//! w.write(&[0; 8])?;
//! w.write(&[0; 8])?;
//! w.end()?;
//! let (bytes, len) = w.finish()?;
//! assert_eq!(bytes.into_inner().len() as u64, len);
//! # Ok::<(), std::io::Error>(())
//! ```

use std::io::{Seek, SeekFrom, Write};

use xxhash_rust::xxh3::Xxh3Default;
use zerocopy::IntoBytes;
use zerocopy::little_endian::{U32, U64};

use super::format::{
    Counts, HEADER_SIZE, Header, MAGIC, SECTION_ALIGN, SectionEntry, SectionKind, VERSION,
};

/// Writes a database file section by section (see the module docs). The caller writes
/// every [`SectionKind`] once, in any order; `open` checks the result.
pub struct DatabaseWriter<W: Write + Seek> {
    out: W,
    counts: Counts,
    /// Bytes written so far (the offset of the next byte).
    at: u64,
    /// Hash of every byte after the header.
    body: Xxh3Default,
    entries: Vec<SectionEntry>,
    /// The section being written: kind, offset, hash.
    open: Option<(SectionKind, u64, Xxh3Default)>,
}

const ZEROS: [u8; SECTION_ALIGN] = [0; SECTION_ALIGN];

impl<W: Write + Seek> DatabaseWriter<W> {
    /// Starts a file at the current position of `out` (which must be its start): a
    /// placeholder header, filled in by [`DatabaseWriter::finish`].
    pub fn new(mut out: W, counts: Counts) -> std::io::Result<Self> {
        out.write_all(&[0; HEADER_SIZE])?;
        Ok(DatabaseWriter {
            out,
            counts,
            at: HEADER_SIZE as u64,
            body: Xxh3Default::new(),
            entries: Vec::new(),
            open: None,
        })
    }

    /// Writes bytes of the body (hashed).
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.out.write_all(bytes)?;
        self.body.update(bytes);
        if let Some((_, _, h)) = &mut self.open {
            h.update(bytes);
        }
        self.at += bytes.len() as u64;
        Ok(())
    }

    /// Zero bytes up to the next multiple of [`SECTION_ALIGN`].
    fn pad(&mut self) -> std::io::Result<()> {
        let n = (SECTION_ALIGN - self.at as usize % SECTION_ALIGN) % SECTION_ALIGN;
        self.put(&ZEROS[..n])
    }

    /// Starts a section; its bytes follow with [`DatabaseWriter::write`].
    pub fn begin(&mut self, kind: SectionKind) -> std::io::Result<()> {
        assert!(self.open.is_none(), "section begun inside another");
        self.pad()?;
        self.open = Some((kind, self.at, Xxh3Default::new()));
        Ok(())
    }

    /// Appends bytes to the section begun last.
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        assert!(self.open.is_some(), "bytes written outside a section");
        self.put(bytes)
    }

    /// Ends the section begun last.
    pub fn end(&mut self) -> std::io::Result<()> {
        let (kind, offset, hash) = self.open.take().expect("no section to end");
        self.entries.push(SectionEntry {
            kind: U32::new(kind as u32),
            element_size: U32::new(kind.element_size() as u32),
            offset: U64::new(offset),
            length: U64::new(self.at - offset),
            checksum: U64::new(hash.digest()),
        });
        Ok(())
    }

    /// Writes a whole section.
    pub fn section(&mut self, kind: SectionKind, bytes: &[u8]) -> std::io::Result<()> {
        self.begin(kind)?;
        self.write(bytes)?;
        self.end()
    }

    /// Writes the section table and the header; returns the writer and the file's length.
    pub fn finish(mut self) -> std::io::Result<(W, u64)> {
        assert!(self.open.is_none(), "a section was not ended");
        self.pad()?;
        let table_offset = self.at;
        let entries = std::mem::take(&mut self.entries);
        let table = entries.as_bytes();
        self.put(table)?;
        let c = self.counts;
        let mut header = Header {
            magic: MAGIC,
            version: U32::new(VERSION),
            header_size: U32::new(HEADER_SIZE as u32),
            file_length: U64::new(self.at),
            frames: U64::new(c.frames as u64),
            padded_frames: U64::new(c.padded as u64),
            dims: U32::new(c.dims as u32),
            clips: U32::new(c.clips as u32),
            strides: U32::new(c.strides as u32),
            legs: U32::new(c.legs as u32),
            section_count: U32::new(entries.len() as u32),
            reserved0: U32::new(0),
            table_offset: U64::new(table_offset),
            table_checksum: U64::new(xxhash_rust::xxh3::xxh3_64(table)),
            body_checksum: U64::new(self.body.digest()),
            header_checksum: U64::new(0),
            reserved: [0; 32],
        };
        header.header_checksum = U64::new(xxhash_rust::xxh3::xxh3_64(header.as_bytes()));
        let end = self.at;
        self.out.seek(SeekFrom::Start(0))?;
        self.out.write_all(header.as_bytes())?;
        self.out.seek(SeekFrom::Start(end))?;
        self.out.flush()?;
        Ok((self.out, end))
    }
}

/// A whole file in memory from its sections, in the order given (the tests' and
/// [`Database::with_index`](crate::db::Database::with_index)'s assembler).
pub fn assemble(counts: Counts, sections: &[(SectionKind, &[u8])]) -> Vec<u8> {
    let run = || -> std::io::Result<Vec<u8>> {
        let mut w = DatabaseWriter::new(std::io::Cursor::new(Vec::new()), counts)?;
        for (kind, bytes) in sections {
            w.section(*kind, bytes)?;
        }
        Ok(w.finish()?.0.into_inner())
    };
    run().expect("writing to memory does not fail")
}
