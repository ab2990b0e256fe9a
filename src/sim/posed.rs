//! Metrics of what the user gets: the posed skeleton after IK, in the world, against the
//! ground under it. Nothing here is weighted.

use glam::Vec3;

use super::{CONTACT_TOLERANCE, POP_ACCELERATION, Recording};
use crate::runtime::ground::Ground;

/// The raw samples of one character (kept for percentiles over many characters).
#[derive(Debug, Clone, Default)]
pub struct PosedSamples {
    /// Per planted foot-frame: the lowest sole point's distance from the ground under it
    /// (absolute), metres.
    pub contact: Vec<f64>,
    /// Per pair of consecutive planted frames of a foot: how far the sole point in contact
    /// moved horizontally, metres: the one that moved least of those on the ground
    /// (within [`CONTACT_TOLERANCE`]) at both frames (a foot rolling about the point that
    /// is down holds), else the lower one now.
    pub slide: Vec<f64>,
    /// Foot-frames.
    pub foot_frames: usize,
    /// Foot-frames with a sole point or a foot or toe joint more than
    /// [`CONTACT_TOLERANCE`] below the ground.
    pub penetrating: usize,
    /// The largest deviation of any bone from its rest length, metres.
    pub bone_error_max: f64,
    /// Joint-frames whose acceleration exceeds [`POP_ACCELERATION`].
    pub pops: usize,
    /// Seconds simulated.
    pub seconds: f64,
}

impl PosedSamples {
    /// Moves `other`'s samples into these.
    pub fn append(&mut self, other: &mut PosedSamples) {
        self.contact.append(&mut other.contact);
        self.slide.append(&mut other.slide);
        self.foot_frames += other.foot_frames;
        self.penetrating += other.penetrating;
        self.bone_error_max = self.bone_error_max.max(other.bone_error_max);
        self.pops += other.pops;
        self.seconds += other.seconds;
    }
}

/// The joint-based figures of one character, measured frame by frame as the run goes (so
/// the joints need not be kept): pops, bone lengths and penetration.
#[derive(Debug, Clone, Default)]
pub struct JointMeter {
    /// The last two frames' joints and skeletons (oldest first).
    before: [(Option<usize>, Vec<Vec3>); 2],
    /// Joint-frames whose acceleration exceeds [`POP_ACCELERATION`].
    pub pops: usize,
    /// The largest deviation of any bone from its rest length, metres.
    pub bone_error_max: f64,
    /// Foot-frames.
    pub foot_frames: usize,
    /// Foot-frames with a sole point or a foot or toe joint more than
    /// [`CONTACT_TOLERANCE`] below the ground.
    pub penetrating: usize,
}

impl JointMeter {
    /// Measures one frame: the character's skeleton and world joints (`None`: not
    /// recorded), and each foot's heel and toe sole points.
    pub fn frame(
        &mut self,
        rec: &Recording,
        ground: &dyn Ground,
        joints: Option<(usize, &[Vec3])>,
        soles: &[[Vec3; 2]],
    ) {
        let foot_joints = joints.and_then(|(s, js)| Some((js, rec.foot_joints.get(s)?)));
        for (k, &[heel, toe]) in soles.iter().enumerate() {
            self.foot_frames += 1;
            let mut lowest = height(ground, heel).min(height(ground, toe));
            if let Some((js, fj)) = foot_joints
                && let Some(pair) = fj.get(k)
                && js.len() > pair[0].max(pair[1])
            {
                lowest = lowest
                    .min(height(ground, js[pair[0]]))
                    .min(height(ground, js[pair[1]]));
            }
            if lowest < -CONTACT_TOLERANCE {
                self.penetrating += 1;
            }
        }
        let Some((s, js)) = joints else {
            self.before = Default::default();
            return;
        };
        // Bone lengths.
        if let (Some(rest), Some(parents)) = (rec.rest_lengths.get(s), rec.parents.get(s)) {
            for (j, (&len, &p)) in rest.iter().zip(parents).enumerate() {
                if p < 0 || !len.is_finite() || j >= js.len() || p as usize >= js.len() {
                    continue;
                }
                let d = ((js[j] - js[p as usize]).length() - len).abs() as f64;
                self.bone_error_max = self.bone_error_max.max(d);
            }
        }
        // Pops: second differences over three frames of one skeleton (the middle one's).
        let [(s0, a), (s1, b)] = &self.before;
        if *s0 == Some(s) && *s1 == Some(s) {
            let limit = POP_ACCELERATION * rec.dt * rec.dt;
            for j in 0..b.len().min(a.len()).min(js.len()) {
                let acc = js[j] - 2.0 * b[j] + a[j];
                self.pops += usize::from(acc.length() > limit);
            }
        }
        // Keep this frame (reusing the oldest buffer: no allocation once warm).
        self.before.swap(0, 1);
        let (skel, buf) = &mut self.before[1];
        *skel = Some(s);
        buf.clear();
        buf.extend_from_slice(js);
    }
}

/// The figures of the posed skeleton, for one character or a whole run.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PosedFigures {
    /// Contact: mean distance of a planted foot's lowest sole point from the ground, metres.
    pub contact_mean_m: f64,
    /// Its 99th percentile, metres.
    pub contact_p99_m: f64,
    /// Share of planted foot-frames beyond 1 cm.
    pub contact_over_1cm: f64,
    /// Planted slide of the sole point in contact, unweighted: mean, mm per frame.
    pub slide_mean_mm: f64,
    /// Its 99th percentile, mm per frame.
    pub slide_p99_mm: f64,
    /// Its largest, mm per frame.
    pub slide_max_mm: f64,
    /// Share of foot-frames with a sole point or foot/toe joint over 1 cm below the ground.
    pub penetration: f64,
    /// Largest deviation of any bone from its rest length, metres.
    pub bone_error_max_m: f64,
    /// Joint-frames with an acceleration spike per character-second.
    pub pops_per_second: f64,
}

impl PosedFigures {
    /// The figures of `p` (sorts its samples).
    pub fn of(p: &mut PosedSamples) -> PosedFigures {
        let limit = CONTACT_TOLERANCE as f64;
        let over = p.contact.iter().filter(|&&h| h > limit).count();
        PosedFigures {
            contact_mean_m: mean(&p.contact),
            contact_over_1cm: if p.contact.is_empty() {
                0.0
            } else {
                over as f64 / p.contact.len() as f64
            },
            contact_p99_m: quantile(&mut p.contact, 0.99),
            slide_mean_mm: mean(&p.slide) * 1e3,
            slide_max_mm: p.slide.iter().copied().fold(0.0, f64::max) * 1e3,
            slide_p99_mm: quantile(&mut p.slide, 0.99) * 1e3,
            penetration: if p.foot_frames > 0 {
                p.penetrating as f64 / p.foot_frames as f64
            } else {
                0.0
            },
            bone_error_max_m: p.bone_error_max,
            pops_per_second: if p.seconds > 0.0 {
                p.pops as f64 / p.seconds
            } else {
                0.0
            },
        }
    }
}

fn height(ground: &dyn Ground, p: Vec3) -> f32 {
    ground
        .ground_under(p.x, p.z, p.y)
        .map_or(f32::INFINITY, |h| p.y - h.height)
}

/// Measures character `c` of `rec` over `ground`: contact and slide from the recorded
/// feet; pops, bones and penetration from the joint meter the run kept for it (or, for a
/// recording that holds the joints instead, by metering them now).
pub fn measure_character(rec: &Recording, ground: &dyn Ground, c: usize) -> PosedSamples {
    let n = rec.names.len();
    let legs = rec.legs;
    let frames = rec.frames;
    let soles = |f: usize, k: usize| rec.soles[(f * n + c) * legs + k];
    let meter = match rec.joint_meters.get(c) {
        Some(m) => m.clone(),
        None => {
            let mut m = JointMeter::default();
            for f in 0..frames {
                let joints = rec.joints.get(f * n + c).map(|(s, js)| (*s, &js[..]));
                m.frame(
                    rec,
                    ground,
                    joints,
                    &rec.soles[(f * n + c) * legs..][..legs],
                );
            }
            m
        }
    };
    let mut out = PosedSamples {
        seconds: frames as f64 * rec.dt as f64,
        foot_frames: meter.foot_frames,
        penetrating: meter.penetrating,
        bone_error_max: meter.bone_error_max,
        pops: meter.pops,
        ..PosedSamples::default()
    };
    let planted = |f: usize, k: usize| rec.feet[(f * n + c) * legs + k][4] > 0.5;
    for f in 0..frames {
        for k in 0..legs {
            let [heel, toe] = soles(f, k);
            let (hh, ht) = (height(ground, heel), height(ground, toe));
            if planted(f, k) {
                out.contact.push(hh.min(ht).abs() as f64);
                if f > 0 && planted(f - 1, k) {
                    let [ph, pt] = soles(f - 1, k);
                    let moved = |a: Vec3, b: Vec3| Vec3::new(a.x - b.x, 0.0, a.z - b.z).length();
                    // The foot holds if a sole point on the ground (within the tolerance) at
                    // both frames stays put: rolling from heel to toe about the point that
                    // is down is not sliding. Without one, the lower point now.
                    let near = |now: f32, before: Vec3| {
                        now.abs() <= CONTACT_TOLERANCE
                            && height(ground, before).abs() <= CONTACT_TOLERANCE
                    };
                    let mut d = f32::INFINITY;
                    if near(hh, ph) {
                        d = d.min(moved(heel, ph));
                    }
                    if near(ht, pt) {
                        d = d.min(moved(toe, pt));
                    }
                    if !d.is_finite() {
                        d = if hh <= ht {
                            moved(heel, ph)
                        } else {
                            moved(toe, pt)
                        };
                    }
                    if d.is_finite() {
                        out.slide.push(d as f64);
                    }
                }
            }
        }
    }
    out
}

/// The `q` quantile of `v` (nearest rank; 0 when empty). Sorts `v`.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The mean of `v` (0 when empty).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::ground::FlatGround;

    /// A recording of one one-legged character with a planted foot on flat ground.
    fn recording(frames: usize, foot: impl Fn(usize) -> (Vec3, bool)) -> Recording {
        let mut rec = Recording {
            dt: 1.0 / 60.0,
            legs: 1,
            names: vec!["a".into()],
            frames,
            parents: vec![vec![-1, 0]],
            rest_lengths: vec![vec![f32::NAN, 0.5]],
            foot_joints: vec![vec![[1, 1]]],
            ..Recording::default()
        };
        for f in 0..frames {
            let (p, planted) = foot(f);
            rec.feet
                .push([p.x, p.y, p.z, 0.0, f32::from(u8::from(planted)), 0.0]);
            rec.soles.push([p, p + Vec3::new(0.0, 0.0, 0.2)]);
            rec.joints
                .push((0, vec![p + Vec3::new(0.0, 0.6, 0.0), p + Vec3::Y * 0.1]));
        }
        rec
    }

    #[test]
    fn a_sliding_foot_in_the_air_counts_in_full() {
        // Planted, 10 cm up, sliding 1 cm a frame: the height-weighted skate would say 0.
        let rec = recording(60, |f| (Vec3::new(0.01 * f as f32, 0.1, 0.0), true));
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert_eq!(m.contact.len(), 60);
        assert!(m.contact.iter().all(|&h| (h - 0.1).abs() < 1e-6));
        assert_eq!(m.slide.len(), 59);
        assert!(m.slide.iter().all(|&d| (d - 0.01).abs() < 1e-6));
        assert_eq!(m.penetrating, 0);
        // The bone from joint 0 to 1 is 0.5 long at rest and 0.5 here.
        assert!(m.bone_error_max < 1e-6);
        assert_eq!(m.pops, 0);
    }

    #[test]
    fn a_foot_rolling_about_its_heel_holds_and_a_sliding_one_does_not() {
        // The heel stays on the ground at the origin; the toe, 20 cm ahead, comes down onto
        // it and turns about the heel by 2 degrees a frame, and as it touches the heel
        // starts to rise: the heel held, no slide (the toe's last swing is not a slide).
        let mut rec = recording(20, |_| (Vec3::ZERO, true));
        for f in 0..20 {
            let a = (2.0 * f as f32).to_radians();
            let toe = Vec3::new(0.2 * a.sin(), 0.004 * (19 - f) as f32, 0.2 * a.cos());
            let heel = Vec3::new(0.0, if f == 19 { 0.002 } else { 0.0 }, 0.0);
            rec.soles[f] = [heel, toe];
        }
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert!(m.slide.iter().all(|&d| d < 1e-6), "{:?}", m.slide);
        // Both points sliding 2 mm a frame on the ground: a slide of 2 mm.
        let mut rec = recording(20, |_| (Vec3::ZERO, true));
        for f in 0..20 {
            let p = Vec3::new(0.002 * f as f32, 0.0, 0.0);
            rec.soles[f] = [p, p + Vec3::new(0.0, 0.0, 0.2)];
        }
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert!(
            m.slide.iter().all(|&d| (d - 0.002).abs() < 1e-6),
            "{:?}",
            m.slide
        );
    }

    #[test]
    fn penetration_bones_and_pops_are_seen() {
        let rec = recording(30, |f| {
            let y = if f == 15 { -0.05 } else { 0.0 };
            (Vec3::new(0.0, y, 0.0), false)
        });
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert!(m.contact.is_empty() && m.slide.is_empty());
        assert_eq!(m.penetrating, 1);
        // A 5 cm dip for one frame is a pop of both joints at frames 14, 15 and 16.
        assert_eq!(m.pops, 6);
        assert!(m.bone_error_max < 1e-6);
        let mut stretched = recording(3, |_| (Vec3::ZERO, true));
        stretched.joints[1].1[0].y += 0.02;
        let m = measure_character(&stretched, &FlatGround { height: 0.0 }, 0);
        assert!((m.bone_error_max - 0.02).abs() < 1e-6);
    }
}
