//! The animation core shared by the offline and runtime halves: skeletons, per-frame pose
//! columns, forward kinematics, leg rigs and root motion.

pub mod clip;
pub mod fk;
pub mod poses;
pub mod rig;
pub mod root_motion;
pub mod rotation;
pub mod skeleton;
pub mod stride;

pub use clip::Clip;
pub use poses::PoseColumns;
pub use rig::{Leg, LegKind, Rig, Side, SolePoint};
pub use root_motion::RootMotion;
pub use skeleton::{Channel, EndSite, Joint, Skeleton};
