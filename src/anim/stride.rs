//! Strides and per-frame footbase trajectories: the data that lets a clip walk in any
//! direction, stride length and height.
//!
//! A **footstep** is where a planted foot's footbase rests (position and yaw). A **stride**
//! of a foot runs from one footstep (its *previous* footstep, at the stance frame of one
//! plant) to the next (the stance frame of its next plant). Every frame of every foot is
//! encoded relative to the stride it is in, as a [`TrajectorySample`]:
//!
//! ```text
//!  progression p   base   = lerp(prev.pos, next.pos, p)            (not clamped: overshoot)
//!  offset (a,l,u)  pos    = base + R(frame yaw) · (a, u, l)-as-(lateral x, up y, along z)
//!  rotation r      yaw    = lerp_angle(prev.yaw, next.yaw, p) + r
//!  frame yaw       ordinary stride:   heading of next.pos − prev.pos (the stride direction)
//!                  stationary stride: lerp_angle(prev.yaw, next.yaw, p)
//! ```
//!
//! * While the foot is planted on its previous footstep, `p = 0` exactly and the offset is
//!   what the footbase does relative to that footstep (zero for a perfectly still foot);
//!   while planted on the next one, `p = 1`. The sample's flags say which.
//! * In the swing, `p` is the projection of the footbase onto the stride: 0 → 1, above 1
//!   when the foot overshoots. The offset is then lateral and vertical only.
//! * **Stationary strides** (in-place steps: the two footsteps closer than the analysis'
//!   threshold) cannot divide by their length: `p` follows time instead (smoothstep from
//!   lift-off to strike) and offsets are taken in the interpolated foot yaw frame.
//! * **Before a foot's first plant** (a clip that starts mid-swing) the stride's previous
//!   footstep is the footbase at frame 0; **after its last plant** the next footstep is
//!   the footbase at the last frame. Such strides are flagged `PARTIAL_START` /
//!   `PARTIAL_END`. A foot never planted in the clip gets one stride from frame 0 to the
//!   last frame, flagged both.

use glam::Vec3;

use super::rotation::wrap_angle;

/// Where a planted foot rests: footbase position and yaw.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Footstep {
    /// Position (world or clip space), metres.
    pub position: Vec3,
    /// Heading of the foot, radians.
    pub yaw: f32,
}

/// The footbase of a foot at one moment: position and yaw.
pub type Footbase = Footstep;

/// Bit flags of a trajectory sample and of a stride.
pub mod flags {
    /// The foot rests on the stride's previous footstep (p = 0).
    pub const PLANTED_PREV: u8 = 1;
    /// The foot rests on the stride's next footstep (p = 1).
    pub const PLANTED_NEXT: u8 = 2;
    /// The stride is stationary (an in-place step): time-based progression, offsets in the
    /// foot's yaw frame.
    pub const STATIONARY: u8 = 4;
    /// The stride's previous footstep is the footbase at the clip's first frame.
    pub const PARTIAL_START: u8 = 8;
    /// The stride's next footstep is the footbase at the clip's last frame.
    pub const PARTIAL_END: u8 = 16;
    /// The stride wraps around the end of a looping clip.
    pub const WRAPS: u8 = 32;
}

/// One foot at one frame, relative to its stride.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrajectorySample {
    /// Interpolation value between the previous and next footstep (not clamped).
    pub progression: f32,
    /// Translation offset in the stride frame: x lateral (right-handed, +X of the frame),
    /// y up, z along the stride.
    pub offset: Vec3,
    /// Yaw relative to the interpolated footstep yaw, radians.
    pub rotation_offset: f32,
    /// [`flags`] bits.
    pub flags: u8,
}

/// Interpolates between two angles along the shorter way.
#[inline]
pub fn lerp_angle(a: f32, b: f32, t: f32) -> f32 {
    a + wrap_angle(b - a) * t
}

/// Sine and cosine of the yaw of the frame a sample's offset is expressed in: the stride
/// direction for an ordinary stride, the interpolated foot yaw for a stationary one (or for
/// an ordinary stride retargeted to zero length).
#[inline]
fn frame_sin_cos(prev: &Footstep, next: &Footstep, p: f32, stationary: bool) -> (f32, f32) {
    let (dx, dz) = (
        next.position.x - prev.position.x,
        next.position.z - prev.position.z,
    );
    let horizontal = dx * dx + dz * dz;
    // A zero-length (or non-finite) ordinary stride has no direction: use the foot yaw.
    let has_direction = horizontal > 1e-12;
    if stationary || !has_direction {
        lerp_angle(prev.yaw, next.yaw, p).sin_cos()
    } else {
        let inv = horizontal.sqrt().recip();
        (dx * inv, dz * inv)
    }
}

/// Rotates `v` about +Y by the yaw whose sine and cosine are given.
#[inline]
fn rotate_yaw(v: Vec3, (sin, cos): (f32, f32)) -> Vec3 {
    Vec3::new(v.x * cos + v.z * sin, v.y, v.z * cos - v.x * sin)
}

/// Rebuilds the footbase between two footsteps from a stored sample.
///
/// With the footsteps the clip was analysed with, this gives back the clip's own footbase;
/// with others (rotated, longer, higher) it gives the retargeted one. Never allocates and
/// never panics: a non-finite input gives a non-finite output, a zero-length ordinary stride
/// falls back to the stationary frame.
#[inline]
pub fn rebuild_footbase(prev: &Footstep, next: &Footstep, s: &TrajectorySample) -> Footbase {
    let p = s.progression;
    let stationary = s.flags & flags::STATIONARY != 0;
    let base = prev.position.lerp(next.position, p);
    let frame = frame_sin_cos(prev, next, p, stationary);
    Footstep {
        position: base + rotate_yaw(s.offset, frame),
        yaw: lerp_angle(prev.yaw, next.yaw, p) + s.rotation_offset,
    }
}

/// Encodes a footbase relative to a stride: the inverse of [`rebuild_footbase`] for a given
/// progression. Offline code uses it to build trajectories.
pub fn encode_footbase(
    prev: &Footstep,
    next: &Footstep,
    footbase: &Footbase,
    progression: f32,
    flags: u8,
) -> TrajectorySample {
    let stationary = flags & flags::STATIONARY != 0;
    let base = prev.position.lerp(next.position, progression);
    let (sin, cos) = frame_sin_cos(prev, next, progression, stationary);
    TrajectorySample {
        progression,
        offset: rotate_yaw(footbase.position - base, (-sin, cos)),
        rotation_offset: wrap_angle(footbase.yaw - lerp_angle(prev.yaw, next.yaw, progression)),
        flags,
    }
}

/// The strides of a clip, one entry per stride, as parallel arrays (structure of arrays).
/// Frames are clip-local; positions and yaws of footsteps are in the clip's world space;
/// stance offsets are in character space (relative to the root at that frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StrideTable {
    /// Leg index (into the rig).
    pub foot: Vec<u8>,
    /// Frame of the previous footstep's stance (0 for a partial start; negative when a
    /// looping clip's stride began in the previous cycle).
    pub start: Vec<i32>,
    /// Frame of the next footstep's stance (the last frame for a partial end; past the last
    /// frame when a looping clip's stride ends in the next cycle).
    pub end: Vec<i32>,
    /// Previous footstep.
    pub prev: Vec<Footstep>,
    /// Next footstep.
    pub next: Vec<Footstep>,
    /// Next footstep relative to the character at the stride's end frame: where the foot
    /// lands relative to me (what footstep prediction needs).
    pub end_offset: Vec<Footstep>,
    /// Previous footstep relative to the character at the stride's start frame.
    pub start_offset: Vec<Footstep>,
    /// Horizontal distance between the footsteps, metres.
    pub length: Vec<f32>,
    /// Duration, seconds.
    pub duration: Vec<f32>,
    /// [`flags`] bits: `STATIONARY`, `PARTIAL_START`, `PARTIAL_END`, `WRAPS`.
    pub flags: Vec<u8>,
    /// Frame the heel leaves the previous footstep (lift).
    pub lift: Vec<f32>,
    /// Frame the toe leaves it (off).
    pub off: Vec<f32>,
    /// Frame the foot first touches the next footstep (strike).
    pub strike: Vec<f32>,
    /// Frame the foot is flat on it (land).
    pub land: Vec<f32>,
}

impl StrideTable {
    /// Number of strides.
    pub fn len(&self) -> usize {
        self.foot.len()
    }

    /// Whether there are no strides.
    pub fn is_empty(&self) -> bool {
        self.foot.is_empty()
    }

    /// Whether stride `i` is stationary.
    pub fn is_stationary(&self, i: usize) -> bool {
        self.flags[i] & flags::STATIONARY != 0
    }
}

/// Per-frame trajectory samples of every foot: `[foot][frame]`, one column per field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FootTrajectories {
    /// Number of feet.
    pub feet: usize,
    /// Number of frames.
    pub frames: usize,
    /// Stride index (into the [`StrideTable`]) per foot and frame.
    pub stride: Vec<u32>,
    /// Samples per foot and frame.
    pub samples: Vec<TrajectorySample>,
}

impl FootTrajectories {
    /// The sample of `foot` at `frame`.
    pub fn sample(&self, foot: usize, frame: usize) -> &TrajectorySample {
        &self.samples[foot * self.frames + frame]
    }

    /// The stride of `foot` at `frame`.
    pub fn stride_of(&self, foot: usize, frame: usize) -> usize {
        self.stride[foot * self.frames + frame] as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotate_yaw_matches_the_quaternion() {
        let v = Vec3::new(0.3, -0.2, 1.1);
        for yaw in [-2.5f32, -0.3, 0.0, 1.0, 3.0] {
            let a = rotate_yaw(v, yaw.sin_cos());
            let b = crate::anim::rotation::yaw_quat(yaw) * v;
            assert!((a - b).length() < 1e-6);
        }
    }

    #[test]
    fn encode_then_rebuild_is_identity() {
        let prev = Footstep {
            position: Vec3::new(0.1, 0.0, 0.0),
            yaw: 0.2,
        };
        let next = Footstep {
            position: Vec3::new(0.3, 0.05, 1.2),
            yaw: -0.3,
        };
        let fb = Footstep {
            position: Vec3::new(0.25, 0.08, 0.7),
            yaw: 0.05,
        };
        for f in [0, flags::STATIONARY] {
            for p in [0.0, 0.4, 1.3] {
                let s = encode_footbase(&prev, &next, &fb, p, f);
                let r = rebuild_footbase(&prev, &next, &s);
                assert!((r.position - fb.position).length() < 1e-6);
                assert!(wrap_angle(r.yaw - fb.yaw).abs() < 1e-6);
            }
        }
        // Degenerate inputs never panic.
        let z = rebuild_footbase(&prev, &prev, &encode_footbase(&prev, &next, &fb, 0.5, 0));
        assert!(z.position.is_finite());
        let nan = Footstep {
            position: Vec3::NAN,
            yaw: f32::NAN,
        };
        let _ = rebuild_footbase(&nan, &next, &TrajectorySample::default());
    }
}
