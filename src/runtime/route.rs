//! Routes: the paths characters follow on the ground, parameterised by the distance
//! travelled along them (named `Route` so it does not clash with `std::path::Path`).
//!
//! A route is a polyline in the ground plane (its points' heights are ignored: the ground
//! says how high a point is). Distances are horizontal. Splines are sampled into polylines
//! once, when the path is built, so every query is a binary search plus a lerp.

use glam::Vec3;

use crate::anim::rotation::heading_of;
use crate::error::{Error, Result};

/// The most points [`Route::spline`] samples a path into.
pub const MAX_SPLINE_SAMPLES: usize = 1 << 20;

/// A path on the ground: points and the cumulative horizontal distance at each.
///
/// ```
/// use footfall::runtime::route::Route;
/// use glam::Vec3;
///
/// let path = Route::polyline(&[Vec3::ZERO, Vec3::new(0.0, 0.0, 3.0), Vec3::new(4.0, 0.0, 3.0)])?;
/// assert_eq!(path.length(), 7.0);
/// assert_eq!(path.position(5.0), Vec3::new(2.0, 0.0, 3.0));
/// // A point that is not finite is an error, not a path that goes nowhere.
/// assert!(Route::polyline(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 1.0)]).is_err());
/// # Ok::<(), footfall::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    points: Vec<Vec3>,
    distance: Vec<f32>,
    /// For each `BUCKET` metres of distance, the first segment reaching into it: `locate`
    /// starts there instead of searching the whole path.
    buckets: Vec<u32>,
}

/// Metres of path per lookup bucket.
const BUCKET: f32 = 0.5;

fn flat(p: Vec3) -> Vec3 {
    Vec3::new(p.x, 0.0, p.z)
}

impl Route {
    /// A polyline through `points`. Non-finite points are an error naming the index;
    /// repeated points are dropped; a single point is a valid path of length 0.
    pub fn polyline(points: &[Vec3]) -> Result<Route> {
        let mut path = Route {
            points: Vec::with_capacity(points.len()),
            distance: Vec::with_capacity(points.len()),
            buckets: Vec::new(),
        };
        path.set_polyline(points)?;
        Ok(path)
    }

    /// Makes this path the polyline through `points`, as [`Route::polyline`] would, reusing
    /// its storage (no allocation once it has held as many points and as long a path). On
    /// an error the path is unchanged.
    pub fn set_polyline(&mut self, points: &[Vec3]) -> Result<()> {
        if points.is_empty() {
            return Err(Error::InvalidArgument(
                "a path needs at least one point".into(),
            ));
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "path point {i} is not finite: {:?}",
                points[i]
            )));
        }
        let out = &mut self.points;
        out.clear();
        for &p in points {
            let p = flat(p);
            if out.last().is_none_or(|&q| (p - q).length() > 1e-6) {
                out.push(p);
            }
        }
        let distance = &mut self.distance;
        distance.clear();
        let mut total = 0.0f32;
        for (i, p) in out.iter().enumerate() {
            if i > 0 {
                total += (*p - out[i - 1]).length();
            }
            distance.push(total);
        }
        let len = total;
        let count = if len.is_finite() {
            ((len / BUCKET) as usize + 1).min(1 << 20)
        } else {
            1
        };
        let buckets = &mut self.buckets;
        buckets.clear();
        let mut seg = 0usize;
        for b in 0..count {
            let start = b as f32 * BUCKET;
            while seg + 2 < distance.len() && distance[seg + 1] <= start {
                seg += 1;
            }
            buckets.push(seg as u32);
        }
        Ok(())
    }

    /// A centripetal Catmull-Rom spline through `points`, sampled every `spacing` metres
    /// (at least 4 samples per segment). A spacing that would give more than
    /// [`MAX_SPLINE_SAMPLES`] samples is an error.
    pub fn spline(points: &[Vec3], spacing: f32) -> Result<Route> {
        let coarse = Route::polyline(points)?;
        if coarse.points.len() < 3 || !(spacing.is_finite() && spacing > 0.0) {
            return Ok(coarse);
        }
        let estimate = coarse.length() / spacing + 5.0 * coarse.points.len() as f32;
        if estimate.is_nan() || estimate > MAX_SPLINE_SAMPLES as f32 {
            return Err(Error::InvalidArgument(format!(
                "a spline sampled every {spacing} m along {} m would have more than {MAX_SPLINE_SAMPLES} points",
                coarse.length()
            )));
        }
        let p = &coarse.points;
        let n = p.len();
        let get = |i: isize| -> Vec3 {
            if i < 0 {
                2.0 * p[0] - p[1]
            } else if i as usize >= n {
                2.0 * p[n - 1] - p[n - 2]
            } else {
                p[i as usize]
            }
        };
        let mut samples = vec![p[0]];
        for i in 0..n - 1 {
            let (p0, p1, p2, p3) = (
                get(i as isize - 1),
                get(i as isize),
                get(i as isize + 1),
                get(i as isize + 2),
            );
            let knot = |a: Vec3, b: Vec3| (b - a).length().sqrt().max(1e-4);
            let (t1, t2, t3) = {
                let t1 = knot(p0, p1);
                let t2 = t1 + knot(p1, p2);
                (t1, t2, t2 + knot(p2, p3))
            };
            let steps = (((p2 - p1).length() / spacing).ceil() as usize).max(4);
            for k in 1..=steps {
                let t = t1 + (t2 - t1) * k as f32 / steps as f32;
                let a1 = p0 * ((t1 - t) / t1) + p1 * (t / t1);
                let a2 = p1 * ((t2 - t) / (t2 - t1)) + p2 * ((t - t1) / (t2 - t1));
                let a3 = p2 * ((t3 - t) / (t3 - t2)) + p3 * ((t - t2) / (t3 - t2));
                let b1 = a1 * ((t2 - t) / t2) + a2 * (t / t2);
                let b2 = a2 * ((t3 - t) / (t3 - t1)) + a3 * ((t - t1) / (t3 - t1));
                samples.push(b1 * ((t2 - t) / (t2 - t1)) + b2 * ((t - t1) / (t2 - t1)));
            }
        }
        Route::polyline(&samples)
    }

    /// Total horizontal length, metres.
    pub fn length(&self) -> f32 {
        self.distance.last().copied().unwrap_or(0.0)
    }

    /// Distance left from `s` to the end (0 past the end).
    pub fn remaining(&self, s: f32) -> f32 {
        (self.length() - self.clamp(s)).max(0.0)
    }

    fn clamp(&self, s: f32) -> f32 {
        if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, self.length())
        }
    }

    /// The segment holding distance `s` and the fraction along it (the last segment whose
    /// start is at or before `s`).
    fn locate(&self, s: f32) -> (usize, f32) {
        let s = self.clamp(s);
        if self.points.len() < 2 {
            return (0, 0.0);
        }
        let last = self.points.len() - 2;
        let b = ((s / BUCKET) as usize).min(self.buckets.len() - 1);
        let mut i = (self.buckets[b] as usize).min(last);
        while i < last && self.distance[i + 1] <= s {
            i += 1;
        }
        let len = self.distance[i + 1] - self.distance[i];
        (
            i,
            if len > 0.0 {
                (s - self.distance[i]) / len
            } else {
                0.0
            },
        )
    }

    /// The point at distance `s` (clamped to the path; NaN is the start).
    pub fn position(&self, s: f32) -> Vec3 {
        let (i, u) = self.locate(s);
        match self.points.get(i + 1) {
            Some(&b) => self.points[i].lerp(b, u),
            None => self.points[0],
        }
    }

    /// Unit horizontal direction of travel at `s` (+Z for a single-point path).
    pub fn tangent(&self, s: f32) -> Vec3 {
        let (i, _) = self.locate(s);
        match self.points.get(i + 1) {
            Some(&b) => (b - self.points[i]).normalize_or(Vec3::Z),
            None => Vec3::Z,
        }
    }

    /// Heading (yaw) of the tangent at `s`.
    pub fn heading(&self, s: f32) -> f32 {
        heading_of(self.tangent(s))
    }

    /// The distance along the path of the point nearest to `p` (horizontally).
    pub fn closest(&self, p: Vec3) -> f32 {
        let p = flat(p);
        if !p.is_finite() || self.points.len() < 2 {
            return 0.0;
        }
        let mut best = (f32::INFINITY, 0.0f32);
        for i in 0..self.points.len() - 1 {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab = b - a;
            let u = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
            let d = (a + ab * u - p).length_squared();
            if d < best.0 {
                best = (
                    d,
                    self.distance[i] + u * (self.distance[i + 1] - self.distance[i]),
                );
            }
        }
        best.1
    }

    /// The path's points (ground plane).
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_positions_and_tangents() {
        let p = Route::polyline(&[
            Vec3::ZERO,
            Vec3::new(0.0, 5.0, 3.0),
            Vec3::new(4.0, 0.0, 3.0),
        ])
        .unwrap();
        assert!((p.length() - 7.0).abs() < 1e-6);
        assert!((p.position(1.5) - Vec3::new(0.0, 0.0, 1.5)).length() < 1e-6);
        assert!((p.position(5.0) - Vec3::new(2.0, 0.0, 3.0)).length() < 1e-6);
        assert!((p.tangent(5.0) - Vec3::X).length() < 1e-6);
        assert_eq!(p.position(-1.0), Vec3::ZERO);
        assert_eq!(p.position(f32::NAN), Vec3::ZERO);
        assert!((p.position(100.0) - Vec3::new(4.0, 0.0, 3.0)).length() < 1e-6);
        assert!((p.remaining(5.0) - 2.0).abs() < 1e-6);
        assert!((p.closest(Vec3::new(2.5, 0.0, 4.0)) - 5.5).abs() < 1e-5);
    }

    #[test]
    fn degenerate_paths_are_defined() {
        assert!(Route::polyline(&[]).is_err());
        let e = Route::polyline(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)]).unwrap_err();
        assert!(e.to_string().contains("point 1"), "{e}");
        let one = Route::polyline(&[Vec3::new(1.0, 0.0, 2.0), Vec3::new(1.0, 0.0, 2.0)]).unwrap();
        assert_eq!(one.length(), 0.0);
        assert_eq!(one.position(3.0), Vec3::new(1.0, 0.0, 2.0));
        assert_eq!(one.tangent(0.0), Vec3::Z);
        assert_eq!(one.closest(Vec3::ONE), 0.0);
    }

    #[test]
    fn splines_pass_through_their_points_smoothly() {
        let pts = [
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 4.0),
            Vec3::new(4.0, 0.0, 4.0),
            Vec3::new(4.0, 0.0, 8.0),
        ];
        let s = Route::spline(&pts, 0.1).unwrap();
        for p in pts {
            let d = (s.position(s.closest(p)) - p).length();
            assert!(d < 1e-3, "{p:?} off by {d}");
        }
        // No sharp corners: consecutive tangents turn by little.
        let mut prev = s.tangent(0.0);
        let mut t = 0.05;
        while t < s.length() {
            let now = s.tangent(t);
            assert!(prev.dot(now) > 0.9, "kink at {t}");
            prev = now;
            t += 0.05;
        }
    }
}
