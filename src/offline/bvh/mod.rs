//! BVH (Biovision Hierarchy) motion capture: footfall's own parser and writer.
//!
//! The parser accepts every file of the test corpus and the variations found in the wild:
//! a rotation order per joint (any of the six, mixed within a file), position channels on
//! any joint, `End Site` blocks or leaf joints without them, CRLF, LF or mixed line endings,
//! tabs, a UTF-8 byte-order mark, scientific notation, numbers such as `.0083333`, and a
//! missing final newline. Bad input is an error naming the file, line and column and what
//! was expected there.
//!
//! **Translation convention.** A joint's local translation is its `OFFSET`, except for the
//! components its position channels animate, which replace the offset's (this is how every
//! corpus convention reads: LAFAN1 and MANN store the first frame's position as the root
//! `OFFSET`; Bandai animates every joint's position with the rest offset as its value).
//!
//! Lengths stay in file units here; [`crate::offline::import`] converts to metres.

mod parse;
mod write;

pub use parse::{clip_from_channel_values, parse_bvh, parse_bvh_file};
pub use write::{to_bvh_string, write_bvh, write_bvh_file};
