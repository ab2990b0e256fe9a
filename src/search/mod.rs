//! Motion-matching search: find the frame that best matches a query, exactly, fast, for
//! many characters at once and inside a budget.
//!
//! * [`kernel`]: the SIMD kernels (frame costs and box bounds, 16 lanes at a time), one
//!   implementation per instruction set.
//! * [`index`]: the KD-tree hierarchy of boxes over 16-frame blocks, with filter summaries.
//! * [`scan`]: brute force (the reference) and the pruned, exact search.
//! * [`batch`]: batches of requests on a dedicated pool, within a work or time budget.

pub mod batch;
pub mod index;
pub mod kernel;
pub mod query;
pub mod sample;
pub mod scan;

pub use batch::{BatchStats, Budget, Request, Requests, Searcher};
pub use index::{Layout, SearchIndex};
pub use kernel::Kernel;
pub use kernel::Strides;
pub use query::{Filter, Match, Query, SearchResult};
pub use scan::{Scratch, brute_force, search};
