//! Metrics of what the user gets: the posed skeleton after IK, in the world, against the
//! ground under it. Nothing here is weighted.

use glam::Vec3;

use super::{CONTACT_TOLERANCE, POP_ACCELERATION, Recording};
use crate::runtime::ground::Ground;

/// A distribution of non-negative values (metres) kept in logarithmic bins 0.5 % wide:
/// the count, sum, smallest and largest exactly, quantiles to within half a bin. Memory
/// grows with the spread of the values, not their number, so a run of any length meters
/// in the same space.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Distribution {
    bins: std::collections::BTreeMap<i32, u64>,
    count: u64,
    sum: f64,
    min: f64,
    max: f64,
}

/// Values at or below this share the lowest bin, metres.
const DISTRIBUTION_FLOOR: f64 = 1e-9;
/// The bins' relative width.
const DISTRIBUTION_STEP: f64 = 0.005;

impl Distribution {
    /// Adds `v` (negative counts as 0; NaN is ignored).
    pub fn push(&mut self, v: f64) {
        if v.is_nan() {
            return;
        }
        let v = v.max(0.0);
        let bin = if v <= DISTRIBUTION_FLOOR {
            i32::MIN
        } else {
            ((v / DISTRIBUTION_FLOOR).ln() / DISTRIBUTION_STEP.ln_1p()).floor() as i32
        };
        *self.bins.entry(bin).or_insert(0) += 1;
        if self.count == 0 {
            (self.min, self.max) = (v, v);
        } else {
            self.min = self.min.min(v);
            self.max = self.max.max(v);
        }
        self.count += 1;
        self.sum += v;
    }

    /// Adds every value of `other`.
    pub fn merge(&mut self, other: &Distribution) {
        if other.count == 0 {
            return;
        }
        for (&b, &n) in &other.bins {
            *self.bins.entry(b).or_insert(0) += n;
        }
        if self.count == 0 {
            (self.min, self.max) = (other.min, other.max);
        } else {
            self.min = self.min.min(other.min);
            self.max = self.max.max(other.max);
        }
        self.count += other.count;
        self.sum += other.sum;
    }

    /// How many values.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Their mean (0 when empty).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }

    /// The smallest (0 when empty).
    pub fn min(&self) -> f64 {
        self.min
    }

    /// The largest (0 when empty).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The `q` quantile (nearest rank, as [`quantile`]; 0 when empty): the middle of its
    /// bin, within the smallest and largest value.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count - 1) as f64 * q.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0u64;
        for (&b, &n) in &self.bins {
            seen += n;
            if seen > rank {
                let v = if b == i32::MIN {
                    0.0
                } else {
                    DISTRIBUTION_FLOOR * (DISTRIBUTION_STEP.ln_1p() * (b as f64 + 0.5)).exp()
                };
                return v.clamp(self.min, self.max);
            }
        }
        self.max
    }
}

/// What the posed-skeleton figures of one character (or many) are made of.
#[derive(Debug, Clone, Default)]
pub struct PosedSamples {
    /// Per planted foot-frame: the lowest sole point's distance from the ground under it
    /// (absolute), metres.
    pub contact: Distribution,
    /// Planted foot-frames beyond [`CONTACT_TOLERANCE`].
    pub contact_over: u64,
    /// Per pair of consecutive planted frames of a foot: how far the sole point in contact
    /// moved horizontally, metres: the one that moved least of those on the ground
    /// (within [`CONTACT_TOLERANCE`]) at both frames (a foot rolling about the point that
    /// is down holds), else the lower one now.
    pub slide: Distribution,
    /// Foot-frames.
    pub foot_frames: usize,
    /// Foot-frames with a sole point or a foot or toe joint more than
    /// [`CONTACT_TOLERANCE`] below the ground.
    pub penetrating: usize,
    /// The largest deviation of any bone from its rest length, metres.
    pub bone_error_max: f64,
    /// Joint-frames whose acceleration exceeds [`POP_ACCELERATION`].
    pub pops: usize,
    /// The largest second difference of any joint over three frames, metres.
    pub jump_max: f64,
    /// Seconds simulated.
    pub seconds: f64,
}

impl PosedSamples {
    /// Adds `other`'s samples to these.
    pub fn append(&mut self, other: &PosedSamples) {
        self.contact.merge(&other.contact);
        self.contact_over += other.contact_over;
        self.slide.merge(&other.slide);
        self.foot_frames += other.foot_frames;
        self.penetrating += other.penetrating;
        self.bone_error_max = self.bone_error_max.max(other.bone_error_max);
        self.pops += other.pops;
        self.jump_max = self.jump_max.max(other.jump_max);
        self.seconds += other.seconds;
    }
}

/// The posed-skeleton figures of one character, metered frame by frame as the run goes:
/// contact and slide from the sole points, the rest from the joints ([`JointMeter`]).
#[derive(Debug, Clone, Default)]
pub struct PosedMeter {
    /// Pops, bones and penetration.
    pub joints: JointMeter,
    /// Contact and slide so far (with the joint meter's counts once taken by
    /// [`PosedMeter::samples`]).
    contact: Distribution,
    contact_over: u64,
    slide: Distribution,
    /// Last frame's sole points and planted flags per foot.
    before: Vec<([Vec3; 2], bool)>,
    frames: usize,
}

impl PosedMeter {
    /// Measures one frame: the character's skeleton and world joints (`None`: not
    /// recorded), each foot's heel and toe sole points and whether it is planted.
    pub fn frame(
        &mut self,
        rec: &Recording,
        ground: &dyn Ground,
        joints: Option<(usize, &[Vec3])>,
        soles: &[[Vec3; 2]],
        planted: impl Fn(usize) -> bool,
    ) {
        self.joints.frame(rec, ground, joints, soles);
        let first = self.before.is_empty();
        self.before.resize(soles.len(), ([Vec3::ZERO; 2], false));
        for (k, &[heel, toe]) in soles.iter().enumerate() {
            let now = planted(k);
            let ([ph, pt], was) = self.before[k];
            if now {
                let (hh, ht) = (height(ground, heel), height(ground, toe));
                let c = hh.min(ht).abs() as f64;
                self.contact.push(c);
                self.contact_over += u64::from(c > CONTACT_TOLERANCE as f64);
                if !first && was {
                    let d = planted_slide(ground, [heel, toe], [hh, ht], [ph, pt]);
                    if d.is_finite() {
                        self.slide.push(d as f64);
                    }
                }
            }
            self.before[k] = ([heel, toe], now);
        }
        self.frames += 1;
    }

    /// The samples so far, over `dt`-second frames.
    pub fn samples(&self, dt: f32) -> PosedSamples {
        PosedSamples {
            contact: self.contact.clone(),
            contact_over: self.contact_over,
            slide: self.slide.clone(),
            foot_frames: self.joints.foot_frames,
            penetrating: self.joints.penetrating,
            bone_error_max: self.joints.bone_error_max,
            pops: self.joints.pops,
            jump_max: self.joints.jump_max,
            seconds: self.frames as f64 * dt as f64,
        }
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
    /// The largest second difference of any joint over three frames, metres.
    pub jump_max: f64,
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
        // Pops: second differences over three frames of one skeleton or of skeletons with
        // the same hierarchy (a clip and its mirror image: a jump as the character moves
        // between them counts too).
        let [(s0, a), (s1, b)] = &self.before;
        let alike = |o: &Option<usize>| {
            o.is_some_and(|o| {
                o == s
                    || rec
                        .parents
                        .get(o)
                        .is_some_and(|p| Some(p) == rec.parents.get(s))
            })
        };
        if alike(s0) && alike(s1) {
            let limit = POP_ACCELERATION * rec.dt * rec.dt;
            for j in 0..b.len().min(a.len()).min(js.len()) {
                let acc = (js[j] - 2.0 * b[j] + a[j]).length();
                self.pops += usize::from(acc > limit);
                if acc.is_finite() {
                    self.jump_max = self.jump_max.max(acc as f64);
                }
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
    /// The worst pop: the largest second difference of any joint over three frames,
    /// metres (a joint that jumps).
    pub jump_max_m: f64,
}

impl PosedFigures {
    /// The figures of `p`.
    pub fn of(p: &PosedSamples) -> PosedFigures {
        PosedFigures {
            contact_mean_m: p.contact.mean(),
            contact_over_1cm: if p.contact.is_empty() {
                0.0
            } else {
                p.contact_over as f64 / p.contact.count() as f64
            },
            contact_p99_m: p.contact.quantile(0.99),
            slide_mean_mm: p.slide.mean() * 1e3,
            slide_max_mm: p.slide.max() * 1e3,
            slide_p99_mm: p.slide.quantile(0.99) * 1e3,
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
            jump_max_m: p.jump_max,
        }
    }
}

pub(super) fn height(ground: &dyn Ground, p: Vec3) -> f32 {
    ground
        .ground_under(p.x, p.z, p.y)
        .map_or(f32::INFINITY, |h| p.y - h.height)
}

/// How far a foot planted at two consecutive frames slid between them: the horizontal
/// motion of its heel or toe sole point (`soles`, heights above the ground `heights`; the
/// previous frame's points `before`). The foot holds if a sole point on the ground (within
/// the tolerance) at both frames stays put: rolling from heel to toe about the point that is
/// down is not sliding. Without one, the lower point now. The planted-slide metric and the
/// viewer's slide colour both measure it so.
pub(super) fn planted_slide(
    ground: &dyn Ground,
    soles: [Vec3; 2],
    heights: [f32; 2],
    before: [Vec3; 2],
) -> f32 {
    let moved = |a: Vec3, b: Vec3| Vec3::new(a.x - b.x, 0.0, a.z - b.z).length();
    let near = |now: f32, before: Vec3| {
        now.abs() <= CONTACT_TOLERANCE && height(ground, before).abs() <= CONTACT_TOLERANCE
    };
    let mut d = f32::INFINITY;
    for k in 0..2 {
        if near(heights[k], before[k]) {
            d = d.min(moved(soles[k], before[k]));
        }
    }
    if !d.is_finite() {
        let k = if heights[0] <= heights[1] { 0 } else { 1 };
        d = moved(soles[k], before[k]);
    }
    d
}

/// Measures character `c` of `rec` over `ground`: the meter the run kept for it, or, for
/// a recording that holds its frames instead, those frames metered now.
pub fn measure_character(rec: &Recording, ground: &dyn Ground, c: usize) -> PosedSamples {
    if let Some(m) = rec.meters.get(c) {
        return m.posed.samples(rec.dt);
    }
    let (n, legs) = (rec.names.len(), rec.legs);
    let mut m = PosedMeter::default();
    for f in 0..rec.frames {
        let at = (f * n + c) * legs;
        let joints = rec.joints.get(f * n + c).map(|(s, js)| (*s, &js[..]));
        m.frame(rec, ground, joints, &rec.soles[at..at + legs], |k| {
            rec.feet[at + k][4] > 0.5
        });
    }
    m.samples(rec.dt)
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
    fn distributions_give_quantiles_within_half_a_bin() {
        // Against the exact nearest-rank quantile of the same values.
        let mut exact: Vec<f64> = (1..=10_000)
            .map(|i| (i as f64 * 0.37).sin().abs() * 0.05)
            .collect();
        let mut d = Distribution::default();
        for &v in &exact {
            d.push(v);
        }
        let (mut a, mut b) = (Distribution::default(), Distribution::default());
        for (i, &v) in exact.iter().enumerate() {
            if i % 2 == 0 { a.push(v) } else { b.push(v) }
        }
        a.merge(&b);
        assert_eq!((a.count(), a.min(), a.max()), (d.count(), d.min(), d.max()));
        assert!((a.mean() - d.mean()).abs() < 1e-12);
        for q in [0.01, 0.5, 0.99] {
            assert_eq!(a.quantile(q), d.quantile(q));
        }
        assert_eq!(d.count(), 10_000);
        assert!((d.mean() - mean(&exact)).abs() < 1e-12);
        for q in [0.0, 0.1, 0.5, 0.9, 0.99, 1.0] {
            let want = quantile(&mut exact, q);
            let got = d.quantile(q);
            assert!(
                (got - want).abs() <= 0.0026 * want + 1e-9,
                "q {q}: {got} vs {want}"
            );
        }
        assert_eq!(d.quantile(1.0), d.max());
        assert_eq!(Distribution::default().quantile(0.5), 0.0);
    }

    #[test]
    fn a_sliding_foot_in_the_air_counts_in_full() {
        // Planted, 10 cm up, sliding 1 cm a frame: the height-weighted skate would say 0.
        let rec = recording(60, |f| (Vec3::new(0.01 * f as f32, 0.1, 0.0), true));
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert_eq!(m.contact.count(), 60);
        assert!((m.contact.min() - 0.1).abs() < 1e-6 && (m.contact.max() - 0.1).abs() < 1e-6);
        assert_eq!(m.slide.count(), 59);
        assert!((m.slide.min() - 0.01).abs() < 1e-6 && (m.slide.max() - 0.01).abs() < 1e-6);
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
        assert!(m.slide.max() < 1e-6, "{:?}", m.slide);
        // Both points sliding 2 mm a frame on the ground: a slide of 2 mm.
        let mut rec = recording(20, |_| (Vec3::ZERO, true));
        for f in 0..20 {
            let p = Vec3::new(0.002 * f as f32, 0.0, 0.0);
            rec.soles[f] = [p, p + Vec3::new(0.0, 0.0, 0.2)];
        }
        let m = measure_character(&rec, &FlatGround { height: 0.0 }, 0);
        assert!(
            (m.slide.min() - 0.002).abs() < 1e-6 && (m.slide.max() - 0.002).abs() < 1e-6,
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
        assert_eq!(m.contact_over, 0);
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
