//! Shared by the fuzz targets: databases made to pass their header checksums.

#![allow(dead_code)]

use std::mem::offset_of;

use footfall::db::format::{HEADER_SIZE, Header, SECTION_ENTRY_SIZE};

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

fn write_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

/// `data` with `file_length`, `table_checksum` (when the table lies inside the bytes) and
/// `header_checksum` made to match; `None` when there is no whole header.
pub fn with_checksums_fixed(data: &[u8]) -> Option<Vec<u8>> {
    if data.len() < HEADER_SIZE {
        return None;
    }
    let mut b = data.to_vec();
    let len = b.len() as u64;
    write_u64(&mut b, offset_of!(Header, file_length), len);
    let count = read_u32(&b, offset_of!(Header, section_count)) as u64;
    let table = read_u64(&b, offset_of!(Header, table_offset));
    if let Some(end) = count
        .checked_mul(SECTION_ENTRY_SIZE as u64)
        .and_then(|n| n.checked_add(table))
        .filter(|&e| e <= b.len() as u64)
    {
        let sum = xxhash_rust::xxh3::xxh3_64(&b[table as usize..end as usize]);
        write_u64(&mut b, offset_of!(Header, table_checksum), sum);
    }
    let at = offset_of!(Header, header_checksum);
    write_u64(&mut b, at, 0);
    let sum = xxhash_rust::xxh3::xxh3_64(&b[..HEADER_SIZE]);
    write_u64(&mut b, at, sum);
    (b != data).then_some(b)
}
