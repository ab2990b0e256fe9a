//! One character metered frame by frame as the run goes, so nothing per frame needs to be
//! kept: the height-weighted skate of the footbases, path tracking, the stop at the end and
//! the posed skeleton ([`PosedMeter`]).

use glam::Vec3;

use super::posed::PosedMeter;
use super::{Recording, SKATE_HEIGHT};
use crate::runtime::ground::Ground;
use crate::runtime::route::Route;

/// What one frame of one character shows.
pub struct CharacterFrame<'a> {
    /// Root x, y, z, yaw.
    pub root: [f32; 4],
    /// Per foot: footbase x, y, z, yaw, planted (0/1), ground height under it.
    pub feet: &'a [[f32; 6]],
    /// Per foot: heel and toe sole points of the posed foot.
    pub soles: &'a [[Vec3; 2]],
    /// Skeleton and world joints after IK.
    pub joints: Option<(usize, &'a [Vec3])>,
}

/// The running figures of one character.
#[derive(Debug, Clone, Default)]
pub struct CharacterMeter {
    /// The posed skeleton.
    pub posed: PosedMeter,
    /// Height-weighted skate: sum and foot-frames, over every foot-frame and over planted
    /// ones.
    pub skate: (f64, usize),
    /// The same over planted foot-frames.
    pub skate_planted: (f64, usize),
    /// Lateral distance from the path: sum of squares, frames and largest, metres.
    pub path: (f64, usize, f64),
    /// The last frame's root and feet.
    pub last_root: [f32; 4],
    /// Its feet.
    pub last_feet: Vec<[f32; 6]>,
    /// The feet's largest speed over the run's last quarter second, m/s.
    pub feet_speed_at_end: f64,
    /// Frames metered.
    pub frames: usize,
}

impl CharacterMeter {
    /// Meters frame `self.frames` of a run of `total` frames of `dt` seconds, along `path`.
    pub fn frame(
        &mut self,
        rec: &Recording,
        ground: &dyn Ground,
        path: &Route,
        total: usize,
        frame: CharacterFrame,
    ) {
        let f = self.frames;
        let dt = rec.dt;
        if f > 0 {
            let window = ((0.25 / dt).round() as usize)
                .max(1)
                .min(total.saturating_sub(1));
            let end = total.saturating_sub(window);
            for (a, b) in self.last_feet.iter().zip(frame.feet) {
                let h = 0.5 * ((a[1] - a[5]) + (b[1] - b[5]));
                let disp = ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
                let mut v = 0.0;
                if h < SKATE_HEIGHT && disp.is_finite() {
                    let w = 2.0 - 2f32.powf(h.max(0.0) / SKATE_HEIGHT);
                    v = (disp * w) as f64;
                }
                self.skate.0 += v;
                self.skate.1 += 1;
                if a[4] > 0.5 && b[4] > 0.5 {
                    self.skate_planted.0 += v;
                    self.skate_planted.1 += 1;
                }
                if f >= end {
                    let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2))
                        .sqrt();
                    self.feet_speed_at_end = self.feet_speed_at_end.max((d / dt) as f64);
                }
            }
        }
        let r = frame.root;
        let p = Vec3::new(r[0], 0.0, r[2]);
        let q = path.position(path.closest(p));
        let d = Vec3::new(p.x - q.x, 0.0, p.z - q.z).length() as f64;
        self.path.0 += d * d;
        self.path.1 += 1;
        self.path.2 = self.path.2.max(d);
        self.posed
            .frame(rec, ground, frame.joints, frame.soles, |k| {
                frame.feet.get(k).is_some_and(|v| v[4] > 0.5)
            });
        self.last_root = r;
        self.last_feet.clear();
        self.last_feet.extend_from_slice(frame.feet);
        self.frames += 1;
    }
}
