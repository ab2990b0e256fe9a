//! Critically damped springs and inertialization, the smoothing the runtime uses for
//! predicted footstep heights and normals and for blending clip transitions.
//!
//! Formulas after Holden's "Spring-It-On" (the exact, not the Euler-integrated, forms):
//! with damping `y = 2 ln 2 / halflife`, a value `x` with velocity `v` moving toward `goal`
//! for `dt` seconds becomes `goal + e (j0 + j1 dt)`, `v' = e (v − j1 y dt)`, where
//! `j0 = x − goal`, `j1 = v + j0 y`, `e = exp(−y dt)`. Every function accepts any `dt ≥ 0`
//! (0, negative or NaN leave the state as it is; a huge `dt` lands on the goal) and never produces NaN from
//! finite input.

use std::ops::{Add, Mul, Sub};

use glam::{Quat, Vec3};

/// Damping of a critically damped spring whose offset halves in about `halflife` seconds.
#[inline]
pub fn damping(halflife: f32) -> f32 {
    (4.0 * std::f32::consts::LN_2) / (halflife.max(0.0) + 1e-5) / 2.0
}

/// Whether a time step moves anything: positive (not zero, negative or NaN).
#[inline]
fn advances(dt: f32) -> bool {
    dt.partial_cmp(&0.0) == Some(std::cmp::Ordering::Greater)
}

#[inline]
fn decay(y: f32, dt: f32) -> f32 {
    (-y * dt.max(0.0)).exp()
}

/// A value and its velocity, pulled toward a goal by a critically damped spring.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Spring<T> {
    /// Current value.
    pub value: T,
    /// Current velocity.
    pub velocity: T,
}

/// One exact step of a critically damped spring from `x` (velocity `v`) toward `goal`, with
/// damping `y` and `e = exp(-y dt)`.
#[inline]
fn step<T>(x: T, v: T, goal: T, y: f32, e: f32, dt: f32) -> (T, T)
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f32, Output = T>,
{
    let j0 = x - goal;
    let j1 = v + j0 * y;
    ((j0 + j1 * dt) * e + goal, (v - j1 * (y * dt)) * e)
}

/// Values a spring moves: they can tell when they are too small to matter, so a settling
/// spring lands exactly on its goal instead of creeping through subnormal floats (which cost
/// a hundred cycles an operation on x86).
pub trait Settle: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f32, Output = Self> {
    /// Zero.
    const ZERO: Self;
    /// Squared magnitude.
    fn norm2(self) -> f32;
    /// Whether the squared magnitude is below `eps2`.
    #[inline]
    fn below(self, eps2: f32) -> bool {
        self.norm2() < eps2
    }
}

impl Settle for f32 {
    const ZERO: f32 = 0.0;
    #[inline]
    fn norm2(self) -> f32 {
        self * self
    }
}

impl Settle for Vec3 {
    const ZERO: Vec3 = Vec3::ZERO;
    #[inline]
    fn norm2(self) -> f32 {
        self.length_squared()
    }
}

/// Squared distance to the goal below which a spring has settled (0.1 µm).
const SETTLED_VALUE: f32 = 1e-14;
/// Squared velocity below which it has settled (1 µm/s).
const SETTLED_VELOCITY: f32 = 1e-12;

impl<T: Settle> Spring<T> {
    /// Advances toward `goal`; once within a tenth of a micrometre (or a few units in the
    /// last place of a larger goal) and at rest, it sits exactly on the goal.
    pub fn update(&mut self, goal: T, halflife: f32, dt: f32) {
        if !advances(dt) {
            return;
        }
        let y = damping(halflife);
        (self.value, self.velocity) = step(self.value, self.velocity, goal, y, decay(y, dt), dt);
        let near = SETTLED_VALUE.max(goal.norm2() * (8.0 * f32::EPSILON).powi(2));
        if (self.value - goal).below(near) && self.velocity.below(SETTLED_VELOCITY) {
            self.value = goal;
            self.velocity = T::ZERO;
        }
    }
}

/// One time step of decay toward zero with a given half-life, worked out once and applied
/// to many springs (the joints of a pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decay {
    y: f32,
    e: f32,
    dt: f32,
}

impl Decay {
    /// The step of `dt` seconds at `halflife` (no change for a `dt` that does not advance).
    pub fn new(halflife: f32, dt: f32) -> Decay {
        let y = damping(halflife);
        if advances(dt) {
            Decay {
                y,
                e: decay(y, dt),
                dt,
            }
        } else {
            Decay { y, e: 1.0, dt: 0.0 }
        }
    }
}

impl Decay {
    /// The time step, seconds (0 for one that does not advance).
    pub fn dt(&self) -> f32 {
        self.dt
    }
}

impl<T: Settle + PartialEq> Spring<T> {
    /// Decays value and velocity toward zero by one precomputed step; a spring at rest
    /// stays exactly at rest.
    #[inline]
    pub fn decay(&mut self, d: &Decay) {
        self.decay_below(d, SETTLED_VALUE, SETTLED_VELOCITY);
    }

    /// [`Spring::decay`], at rest once the value is within `value` and the velocity within
    /// `velocity` (per second) of zero.
    #[inline]
    pub fn decay_to_rest(&mut self, d: &Decay, value: f32, velocity: f32) {
        self.decay_below(d, value * value, velocity * velocity);
    }

    /// One decay step, at rest below the squared bounds `value2` and `velocity2`.
    #[inline]
    fn decay_below(&mut self, d: &Decay, value2: f32, velocity2: f32) {
        if d.dt == 0.0 || (self.value == T::ZERO && self.velocity == T::ZERO) {
            return;
        }
        (self.value, self.velocity) = step(self.value, self.velocity, T::ZERO, d.y, d.e, d.dt);
        if self.value.below(value2) && self.velocity.below(velocity2) {
            self.value = T::ZERO;
            self.velocity = T::ZERO;
        }
    }
}

/// An offset that decays to zero: added to a signal after a discontinuity (a clip change,
/// a re-based footstep), it hides the jump and fades out without overshoot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inertializer {
    /// Position offset.
    pub offset: Vec3,
    /// Its velocity.
    pub velocity: Vec3,
    /// Rotation offset, as a scaled axis-angle vector.
    pub rotation: Vec3,
    /// Its angular velocity.
    pub angular_velocity: Vec3,
}

impl Inertializer {
    /// Starts a transition from a signal at `src` (with velocity `src_v`) to one at `dst`
    /// (`dst_v`): the offset takes over the difference (adding to what is still decaying).
    pub fn transition(&mut self, src: Vec3, src_v: Vec3, dst: Vec3, dst_v: Vec3) {
        self.offset += src - dst;
        self.velocity += src_v - dst_v;
    }

    /// The same for rotations (shortest way).
    pub fn transition_rotation(&mut self, src: Quat, dst: Quat) {
        let mut d = src * dst.inverse();
        if d.w < 0.0 {
            d = -d;
        }
        let (axis, angle) = d.to_axis_angle();
        let v = axis * angle;
        if v.is_finite() {
            self.rotation += v;
        }
    }

    /// Decays the offsets by `dt`.
    pub fn update(&mut self, halflife: f32, dt: f32) {
        if !advances(dt) || *self == Inertializer::default() {
            return;
        }
        let y = damping(halflife);
        let e = decay(y, dt);
        (self.offset, self.velocity) = step(self.offset, self.velocity, Vec3::ZERO, y, e, dt);
        (self.rotation, self.angular_velocity) =
            step(self.rotation, self.angular_velocity, Vec3::ZERO, y, e, dt);
        // Settled offsets become exactly zero (no creeping through subnormal floats).
        if self.offset.below(SETTLED_VALUE) && self.velocity.below(SETTLED_VELOCITY) {
            self.offset = Vec3::ZERO;
            self.velocity = Vec3::ZERO;
        }
        if self.rotation.below(SETTLED_VALUE) && self.angular_velocity.below(SETTLED_VELOCITY) {
            self.rotation = Vec3::ZERO;
            self.angular_velocity = Vec3::ZERO;
        }
    }

    /// A position with the offset applied.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        p + self.offset
    }

    /// A rotation with the offset applied.
    pub fn apply_rotation(&self, q: Quat) -> Quat {
        let angle = self.rotation.length();
        if angle < 1e-9 {
            q
        } else {
            Quat::from_axis_angle(self.rotation / angle, angle) * q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn springs_reach_their_goal_without_overshoot() {
        let mut s = Spring::<f32>::default();
        let mut prev = 0.0;
        for _ in 0..600 {
            s.update(1.0, 0.1, 1.0 / 120.0);
            assert!(s.value >= prev - 1e-6 && s.value <= 1.0 + 1e-6);
            prev = s.value;
        }
        assert!((s.value - 1.0).abs() < 1e-4);
        // dt = 0 changes nothing; a huge dt lands on the goal; no NaN either way.
        let before = s;
        s.update(5.0, 0.1, 0.0);
        assert_eq!(s, before);
        s.update(5.0, 0.1, 1e9);
        assert!((s.value - 5.0).abs() < 1e-4 && s.velocity.is_finite());
        let mut z = Spring::<f32>::default();
        z.update(1.0, 0.0, 0.01);
        assert!(z.value.is_finite());
    }

    #[test]
    fn inertialization_hides_a_jump_and_fades() {
        let mut i = Inertializer::default();
        i.transition(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
        // Right after the switch the output is still where the old signal was.
        assert_eq!(i.apply(Vec3::ZERO), Vec3::new(0.0, 0.0, 1.0));
        let mut t = 0.0;
        while t < 1.0 {
            i.update(0.1, 1.0 / 60.0);
            t += 1.0 / 60.0;
            assert!(i.offset.z >= -1e-6, "no overshoot");
        }
        assert!(i.offset.length() < 1e-3);
        let q = Quat::from_rotation_y(0.8);
        let mut r = Inertializer::default();
        r.transition_rotation(q, Quat::IDENTITY);
        assert!(r.apply_rotation(Quat::IDENTITY).dot(q).abs() > 1.0 - 1e-5);
    }

    /// Settling springs and offsets end exactly on their goal, and never pass through
    /// subnormal floats on the way (each operation on those costs ~100 cycles on x86).
    #[test]
    fn springs_settle_exactly_without_subnormals() {
        let normal = |v: f32| v == 0.0 || v.is_normal();
        let all_normal = |v: Vec3| normal(v.x) && normal(v.y) && normal(v.z);
        let mut s = Spring::<f32> {
            value: 1.0,
            velocity: 0.0,
        };
        let mut v = Spring::<Vec3>::default();
        let mut i = Inertializer::default();
        i.transition(Vec3::new(0.3, -0.2, 1.0), Vec3::X, Vec3::ZERO, Vec3::ZERO);
        i.transition_rotation(Quat::from_rotation_y(0.5), Quat::IDENTITY);
        let mut o = Spring {
            value: Vec3::new(0.01, 0.0, -0.02),
            velocity: Vec3::ZERO,
        };
        let decay = Decay::new(0.1, 1.0 / 60.0);
        for _ in 0..60 * 60 {
            s.update(0.0, 0.1, 1.0 / 60.0);
            v.update(Vec3::new(0.0, 1.0, 0.0), 0.1, 1.0 / 60.0);
            i.update(0.1, 1.0 / 60.0);
            o.decay(&decay);
            assert!(normal(s.value) && normal(s.velocity));
            assert!(all_normal(v.value) && all_normal(v.velocity));
            assert!(all_normal(i.offset) && all_normal(i.velocity));
            assert!(all_normal(i.rotation) && all_normal(i.angular_velocity));
            assert!(all_normal(o.value) && all_normal(o.velocity));
            let settled_v = v.value == Vec3::Y && v.velocity == Vec3::ZERO;
            if s == Spring::default()
                && settled_v
                && i == Inertializer::default()
                && o == Spring::default()
            {
                break;
            }
        }
        assert_eq!(s, Spring::default());
        assert_eq!(v.value, Vec3::Y);
        assert_eq!(i, Inertializer::default());
        assert_eq!(o, Spring::default());
    }

    /// A decay with a coarser rest reaches exactly zero sooner, from within its bounds and
    /// never before (a value or velocity above them keeps it going).
    #[test]
    fn a_coarser_rest_is_reached_sooner() {
        let decay = Decay::new(0.08, 1.0 / 60.0);
        let start = Spring {
            value: Vec3::new(0.2, -0.1, 0.05),
            velocity: Vec3::new(1.0, 0.0, 0.0),
        };
        let frames = |value: f32, velocity: f32| {
            let mut s = start;
            for n in 1..10_000 {
                let before = s;
                s.decay_to_rest(&decay, value, velocity);
                if s == Spring::default() {
                    // The step that came to rest stepped into the bounds.
                    let mut probe = before;
                    probe.decay(&decay);
                    assert!(probe.value.length() < value && probe.velocity.length() < velocity);
                    return n;
                }
            }
            panic!("never at rest");
        };
        let (fine, coarse) = (frames(1e-7, 1e-6), frames(1e-4, 1e-3));
        assert!(coarse < fine, "{coarse} frames against {fine}");
        assert!(coarse * 3 < fine * 2, "{coarse} frames against {fine}");
    }
}
