//! Root trajectories and footstep plans for synthetic clips.
//!
//! A clip is driven by a few control keys (speed, turn rate) interpolated linearly in time.
//! Integrating them gives the root path; a gait phase that advances at the gait's cadence
//! places each foot's plants: plant `k` of a foot with phase offset `φ` is centred on the
//! moment its phase reaches `k + φ`, under the root at that moment (plus the foot's nominal
//! offset, turned by the heading then), and lasts the gait's duty factor of a cycle.
//! Consecutive plants of a foot at the same place and heading merge into one (standing),
//! unless the clip marches in place on purpose.

use glam::Vec3;

use crate::anim::rotation::yaw_quat;

/// A control key: from time `t` on, speed and turn rate move linearly to the next key's.
#[derive(Debug, Clone, Copy)]
pub struct Key {
    /// Time, seconds.
    pub t: f32,
    /// Speed along the travel direction, m/s.
    pub speed: f32,
    /// Turn rate of the travel direction (and heading), rad/s, positive to the left (+yaw).
    pub turn_rate: f32,
}

/// Gait timing.
#[derive(Debug, Clone, Copy)]
pub struct Gait {
    /// Stride period at zero speed, seconds.
    pub period_at_rest: f32,
    /// Change of stride period per m/s of speed (negative: faster cadence).
    pub period_per_speed: f32,
    /// Fraction of the stride each foot is on the ground.
    pub duty: f32,
    /// Swing clearance, metres.
    pub clearance: f32,
    /// How fast a planted paw rolls forward along the heading during its brief stance
    /// (a galloping dog's paws are never quite still), m/s; 0: planted feet stay put.
    pub slip: f32,
}

impl Gait {
    /// Stride period at `speed`.
    pub fn period(&self, speed: f32) -> f32 {
        (self.period_at_rest + self.period_per_speed * speed.abs()).max(0.2)
    }
}

/// The integrated root path: position and heading sampled finely in time.
#[derive(Debug, Clone)]
pub struct RootPath {
    dt: f32,
    start: f32,
    position: Vec<Vec3>,
    heading: Vec<f32>,
    speed: Vec<f32>,
    phase: Vec<f32>,
}

impl RootPath {
    /// Integrates the keys from `start` to `end` (seconds; may extend past the clip so plants
    /// before its first frame and after its last are known). `facing` is the heading minus
    /// the travel direction (0 forward, π backward, ±π/2 strafing). The path passes through
    /// the origin with heading `initial_heading` at time 0.
    pub fn integrate(
        keys: &[Key],
        gait: &Gait,
        facing: f32,
        initial_heading: f32,
        start: f32,
        end: f32,
    ) -> RootPath {
        let dt = 1.0 / 2400.0;
        let n = ((end - start) / dt).ceil() as usize + 1;
        let control = |t: f32| -> (f32, f32) {
            let i = keys.partition_point(|k| k.t <= t);
            if i == 0 {
                return (keys[0].speed, keys[0].turn_rate);
            }
            if i == keys.len() {
                let k = keys[keys.len() - 1];
                return (k.speed, k.turn_rate);
            }
            let (a, b) = (keys[i - 1], keys[i]);
            let u = ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0);
            (
                a.speed + (b.speed - a.speed) * u,
                a.turn_rate + (b.turn_rate - a.turn_rate) * u,
            )
        };
        // Integrate forward from 0 and backward from 0 so time 0 sits at the origin.
        let i0 = ((0.0 - start) / dt).round() as usize;
        let mut position = vec![Vec3::ZERO; n];
        let mut travel = vec![0.0f32; n];
        let mut speed = vec![0.0f32; n];
        let mut phase = vec![0.0f32; n];
        travel[i0] = initial_heading - facing;
        speed[i0] = control(0.0).0;
        for i in i0 + 1..n {
            let t = start + (i as f32 - 0.5) * dt;
            let (v, w) = control(t);
            travel[i] = travel[i - 1] + w * dt;
            let a = 0.5 * (travel[i] + travel[i - 1]);
            position[i] = position[i - 1] + yaw_quat(a) * Vec3::Z * (v * dt);
            speed[i] = control(start + i as f32 * dt).0;
            phase[i] = phase[i - 1] + dt / gait.period(v);
        }
        for i in (0..i0).rev() {
            let t = start + (i as f32 + 0.5) * dt;
            let (v, w) = control(t);
            travel[i] = travel[i + 1] - w * dt;
            let a = 0.5 * (travel[i] + travel[i + 1]);
            position[i] = position[i + 1] - yaw_quat(a) * Vec3::Z * (v * dt);
            speed[i] = control(start + i as f32 * dt).0;
            phase[i] = phase[i + 1] - dt / gait.period(v);
        }
        let heading = travel.iter().map(|a| a + facing).collect();
        RootPath {
            dt,
            start,
            position,
            heading,
            speed,
            phase,
        }
    }

    fn sample<T: Copy>(&self, v: &[T], t: f32, lerp: impl Fn(T, T, f32) -> T) -> T {
        let x = ((t - self.start) / self.dt).clamp(0.0, (v.len() - 1) as f32);
        let i = (x.floor() as usize).min(v.len() - 2);
        lerp(v[i], v[i + 1], x - i as f32)
    }

    /// Root position on the ground at time `t`.
    pub fn position(&self, t: f32) -> Vec3 {
        self.sample(&self.position, t, |a, b, u| a.lerp(b, u))
    }

    /// Heading at time `t`.
    pub fn heading(&self, t: f32) -> f32 {
        self.sample(&self.heading, t, |a, b, u| a + (b - a) * u)
    }

    /// Speed at time `t`.
    pub fn speed(&self, t: f32) -> f32 {
        self.sample(&self.speed, t, |a, b, u| a + (b - a) * u)
    }

    /// Gait phase (strides since time 0) at time `t`.
    pub fn phase(&self, t: f32) -> f32 {
        self.sample(&self.phase, t, |a, b, u| a + (b - a) * u)
    }

    /// The time at which the gait phase reaches `p` (phase is increasing).
    pub fn time_of_phase(&self, p: f32) -> Option<f32> {
        let i = self.phase.partition_point(|&x| x < p);
        if i == 0 || i >= self.phase.len() {
            return None;
        }
        let (a, b) = (self.phase[i - 1], self.phase[i]);
        let u = if b > a { (p - a) / (b - a) } else { 0.0 };
        Some(self.start + (i as f32 - 1.0 + u) * self.dt)
    }

    /// First and last time covered.
    pub fn span(&self) -> (f32, f32) {
        (
            self.start,
            self.start + (self.position.len() - 1) as f32 * self.dt,
        )
    }
}

/// One planned plant of one foot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// First contact, seconds.
    pub strike: f32,
    /// Last contact, seconds.
    pub off: f32,
    /// Where the foot's reference point rests (on the ground, y = 0).
    pub position: Vec3,
    /// Foot heading during the plant.
    pub yaw: f32,
    /// Velocity of the paw during the plant (it passes `position` mid-stance), m/s.
    pub slip: Vec3,
}

/// Plans the plants of one foot whose nominal position relative to the root is `offset`
/// (character space) and whose phase offset is `phase_offset`.
pub fn plan_plants(
    path: &RootPath,
    gait: &Gait,
    offset: Vec3,
    phase_offset: f32,
    merge_standing: bool,
) -> Vec<Plant> {
    let (t0, t1) = path.span();
    let (p0, p1) = (path.phase(t0), path.phase(t1));
    let mut plants: Vec<Plant> = Vec::new();
    let mut k = (p0 - phase_offset).ceil();
    while k + phase_offset <= p1 {
        if let Some(mid) = path.time_of_phase(k + phase_offset) {
            let half = 0.5 * gait.duty * gait.period(path.speed(mid));
            let yaw = path.heading(mid);
            let mut position = path.position(mid) + yaw_quat(yaw) * offset;
            position.y = 0.0;
            let plant = Plant {
                strike: mid - half,
                off: mid + half,
                position,
                yaw,
                slip: yaw_quat(yaw) * Vec3::Z * gait.slip,
            };
            match plants.last_mut() {
                Some(last)
                    if merge_standing
                        && (last.position - plant.position).length() < 1e-4
                        && (last.yaw - plant.yaw).abs() < 1e-4 =>
                {
                    last.off = plant.off;
                }
                _ => plants.push(plant),
            }
        }
        k += 1.0;
    }
    plants
}
