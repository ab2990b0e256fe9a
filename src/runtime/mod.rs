//! The runtime half: what runs inside a game frame. Everything here works on caller-owned or
//! preallocated buffers, never allocates per frame and never panics on bad input; building
//! a path or a heightfield (between frames) may allocate.
//!
//! The crowd and its frame ([`locomotion`]), paths parameterised by distance ([`route`]),
//! the ground the feet stand on ([`ground`]), two-bone IK ([`ik`]) and critically damped
//! springs and inertialization ([`spring`]). The search lives in [`crate::search`], the
//! database in [`crate::db`], stride rebuilding in [`crate::anim::stride`].

pub mod ground;
pub mod ik;
pub mod locomotion;
pub mod route;
pub mod spring;
