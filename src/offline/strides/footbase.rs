//! The footbase: the horizontal "shadow" of a foot, touching its lowest sole point.
//!
//! After Johansen (2009): with heel point `H`, toe point `T` and foot length `L`, the
//! balance `b = atan(20 (H.y − T.y) / L) / π + 0.5` is 0 when the heel is lower and 1 when
//! the toe is, and the footbase is `F = (1 − b) H + b (T − L d̂)`, where `d̂` is the
//! horizontal heel-to-toe direction: the heel-side point of a foot that follows whichever
//! end is lower, so a foot rolling heel to toe over the ground keeps its footbase still.
//! `F.y` is the height of the lower sole point; the yaw is the heading of `d̂`. Paws (one
//! contact point) use the point itself and the character's heading.

use glam::Vec3;

use crate::anim::rotation::heading_of;
use crate::anim::{Leg, PoseColumns, RootMotion};

/// Johansen's balance sharpness (found by trial and error in his thesis).
pub const BALANCE_SHARPNESS: f32 = 20.0;

/// One foot's footbase over a clip (columns, one value per frame), in world space with root
/// motion applied.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FootbaseTrack {
    /// Footbase position.
    pub position: Vec<Vec3>,
    /// Footbase yaw.
    pub yaw: Vec<f32>,
    /// Height of the heel sole point.
    pub heel_height: Vec<f32>,
    /// Height of the toe sole point.
    pub toe_height: Vec<f32>,
    /// Heel/toe balance (0 heel lower, 1 toe lower).
    pub balance: Vec<f32>,
    /// The point a swing's progression follows: the ankle joint (the paw for one contact
    /// point). Unlike the footbase it moves smoothly while the foot pitches in the air.
    pub swing_point: Vec<Vec3>,
}

impl FootbaseTrack {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.position.len()
    }
}

/// Computes the footbase of `leg` for every frame.
pub fn footbase_track(model: &PoseColumns, leg: &Leg, root: &RootMotion) -> FootbaseTrack {
    let n = model.frames();
    let mut t = FootbaseTrack {
        position: Vec::with_capacity(n),
        yaw: Vec::with_capacity(n),
        heel_height: Vec::with_capacity(n),
        toe_height: Vec::with_capacity(n),
        balance: Vec::with_capacity(n),
        swing_point: Vec::with_capacity(n),
    };
    let l = leg.foot_length;
    let mut last_dir = None;
    for f in 0..n {
        let h = leg.heel.position(model, f);
        let toe = leg.toe_tip.position(model, f);
        let (pos, yaw, b) = if l < 1e-3 {
            t.swing_point.push(toe);
            (toe, root.yaw.get(f).copied().unwrap_or(0.0), 1.0)
        } else {
            let b = (BALANCE_SHARPNESS * (h.y - toe.y) / l).atan() / std::f32::consts::PI + 0.5;
            let d = Vec3::new(toe.x - h.x, 0.0, toe.z - h.z);
            let dir = if d.length_squared() > 1e-10 {
                d.normalize()
            } else {
                last_dir.unwrap_or(Vec3::Z)
            };
            last_dir = Some(dir);
            let p = h * (1.0 - b) + (toe - dir * l) * b;
            t.swing_point.push(model.translation(leg.ankle, f));
            (Vec3::new(p.x, h.y.min(toe.y), p.z), heading_of(dir), b)
        };
        t.position.push(pos);
        t.yaw.push(yaw);
        t.heel_height.push(h.y);
        t.toe_height.push(toe.y);
        t.balance.push(b);
    }
    t
}
