//! # footfall
//!
//! Character locomotion for games: stride retargeting, footstep prediction and motion
//! matching, after Valve's SIGGRAPH 2021 talk "The Right Foot in the Wrong Place".
//!
//! Offline, clips are imported, their strides found and their features baked into a
//! memory-mapped database; at runtime a [`Crowd`](runtime::locomotion::Crowd) searches it
//! (motion matching), predicts every footstep, retargets the strides to land there and
//! solves the legs' IK, within a frame budget. Start with the [`prelude`] and the example
//! on [`Crowd`](runtime::locomotion::Crowd).
//!
//! The crate has two halves:
//!
//! * [`offline`]: import (BVH), leg-rig detection, root-motion extraction, stride analysis,
//!   features, mirroring, the bake and the synthetic data generator. It may allocate, log
//!   and take its time.
//! * the runtime half, which works on caller-owned buffers, never allocates per frame and
//!   never panics on bad input: [`db`] (the memory-mapped database), [`search`] (motion
//!   matching search) and [`runtime`] (paths, ground, IK, springs).
//! * [`anim`], the core both halves share: skeletons, pose columns, forward kinematics, leg
//!   rigs, root motion, strides and footbase rebuilding.
//!
//! Units are metres, seconds and radians; Y is up; right-handed; heading 0 faces +Z.
//!
//! Cargo features: `offline` (import, analysis, the bake, synthetic data, scenarios and
//! simulation; with `toml`) and `cli` (the `footfall` tool; with `clap` and `indicatif`),
//! both on by default. `--no-default-features` builds the runtime alone: [`db`], [`search`],
//! [`runtime`] and [`anim`], for a game build. Engines in C, C++ or C# link the C ABI, the
//! workspace's `footfall-capi` crate (`capi/include/footfall.h`).

#![deny(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]

pub mod anim;
pub mod db;
pub mod error;
#[cfg(feature = "offline")]
pub mod offline;
pub mod runtime;
pub mod search;
#[cfg(feature = "offline")]
pub mod sim;

pub use error::{BvhError, Error, Result};

/// What a frame loop needs, in one `use footfall::prelude::*;`.
pub mod prelude {
    pub use crate::db::Database;
    pub use crate::error::{Error, Result};
    pub use crate::runtime::ground::{FlatGround, Ground, Heightfield};
    pub use crate::runtime::locomotion::{
        CharacterId, Crowd, Facing, FootOutput, FootstepEvent, Goal, LocomotionData, Settings,
    };
    pub use crate::runtime::route::Route;
    pub use crate::search::{Budget, SearchIndex};
}
