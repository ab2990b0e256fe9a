//! Extracting root motion (the simulation bone) from a clip.
//!
//! Position: the mean of the legs' upper joints (the pelvis for a biped, the middle of the
//! body for a quadruped), projected onto the ground (y = 0). Heading: for a biped, the
//! forward direction `(left hips − right hips) × up`; for a quadruped, the direction from
//! the hind to the front upper leg joints. Both are smoothed with a centred Gaussian
//! (σ = 0.1 s by default) that removes the hip sway of the gait cycle; the clip's ends are
//! extended by point reflection, so constant-velocity motion passes through unchanged.

use glam::Vec3;

use crate::anim::rig::{LegKind, Rig, Side};
use crate::anim::rotation::heading_of;
use crate::anim::{PoseColumns, RootMotion};

/// Settings of root-motion extraction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RootMotionOptions {
    /// Gaussian σ for the position, seconds (0 disables smoothing).
    pub position_sigma: f32,
    /// Gaussian σ for the heading, seconds.
    pub heading_sigma: f32,
}

impl Default for RootMotionOptions {
    fn default() -> Self {
        RootMotionOptions {
            position_sigma: 0.1,
            heading_sigma: 0.1,
        }
    }
}

/// Computes the simulation bone of a clip from its model-space poses (metres) and rig.
pub fn extract_root_motion(
    model: &PoseColumns,
    rig: &Rig,
    frame_time: f64,
    options: &RootMotionOptions,
) -> RootMotion {
    let n = model.frames();
    let mean = |f: usize, pick: &dyn Fn(&crate::anim::Leg) -> bool| -> Option<Vec3> {
        let pts: Vec<Vec3> = rig
            .legs
            .iter()
            .filter(|l| pick(l))
            .map(|l| model.translation(l.hip, f))
            .collect();
        (!pts.is_empty()).then(|| pts.iter().copied().sum::<Vec3>() / pts.len() as f32)
    };
    let quadruped = rig.is_quadruped();
    let mut centre = Vec::with_capacity(n);
    let mut raw_yaw = Vec::with_capacity(n);
    let mut prev_yaw = 0.0f32;
    for f in 0..n {
        let c = mean(f, &|_| true).unwrap_or(Vec3::ZERO);
        centre.push(Vec3::new(c.x, 0.0, c.z));
        let forward = if quadruped {
            match (
                mean(f, &|l| l.kind == LegKind::Front),
                mean(f, &|l| l.kind == LegKind::Hind),
            ) {
                (Some(a), Some(b)) => a - b,
                _ => Vec3::ZERO,
            }
        } else {
            match (
                mean(f, &|l| l.side == Side::Left),
                mean(f, &|l| l.side == Side::Right),
            ) {
                (Some(l), Some(r)) => {
                    let a = l - r;
                    Vec3::new(-a.z, 0.0, a.x)
                }
                _ => Vec3::ZERO,
            }
        };
        let yaw = if forward.x.abs() + forward.z.abs() > 1e-9 {
            heading_of(forward)
        } else {
            prev_yaw
        };
        // Unwrap: keep each heading within π of the previous one.
        let unwrapped = prev_yaw + crate::anim::rotation::wrap_angle(yaw - prev_yaw);
        let unwrapped = if f == 0 { yaw } else { unwrapped };
        raw_yaw.push(unwrapped);
        prev_yaw = unwrapped;
    }

    let fps = (1.0 / frame_time) as f32;
    let xs: Vec<f32> = centre.iter().map(|p| p.x).collect();
    let zs: Vec<f32> = centre.iter().map(|p| p.z).collect();
    let xs = gaussian_smooth(&xs, options.position_sigma * fps);
    let zs = gaussian_smooth(&zs, options.position_sigma * fps);
    let yaw = gaussian_smooth(&raw_yaw, options.heading_sigma * fps);
    let position: Vec<Vec3> = xs
        .iter()
        .zip(&zs)
        .map(|(&x, &z)| Vec3::new(x, 0.0, z))
        .collect();
    let mut distance = Vec::with_capacity(n);
    let mut total = 0.0f32;
    for f in 0..n {
        if f > 0 {
            total += (position[f] - position[f - 1]).length();
        }
        distance.push(total);
    }
    RootMotion {
        frame_time,
        position,
        yaw,
        distance,
    }
}

/// Centred Gaussian filter with σ in samples; ends extended by point reflection
/// (`x[-k] = 2 x[0] − x[k]`), which leaves linear signals unchanged.
pub fn gaussian_smooth(x: &[f32], sigma: f32) -> Vec<f32> {
    let n = x.len();
    if n < 2 || sigma <= 0.0 || !sigma.is_finite() {
        return x.to_vec();
    }
    let radius = ((3.0 * sigma).ceil() as usize).max(1);
    let weights: Vec<f32> = (0..=radius)
        .map(|k| (-0.5 * (k as f32 / sigma).powi(2)).exp())
        .collect();
    let sample = |i: isize| -> f32 {
        let last = (n - 1) as isize;
        if i < 0 {
            let m = (-i).min(last);
            2.0 * x[0] - x[m as usize]
        } else if i > last {
            let m = (2 * last - i).max(0);
            2.0 * x[n - 1] - x[m as usize]
        } else {
            x[i as usize]
        }
    };
    (0..n as isize)
        .map(|i| {
            let mut acc = weights[0] * x[i as usize];
            let mut wsum = weights[0];
            for (k, &w) in weights.iter().enumerate().skip(1) {
                let k = k as isize;
                acc += w * (sample(i - k) + sample(i + k));
                wsum += 2.0 * w;
            }
            acc / wsum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_keeps_lines_and_flattens_sway() {
        let line: Vec<f32> = (0..50).map(|i| 0.1 * i as f32 - 2.0).collect();
        for (a, b) in gaussian_smooth(&line, 4.0).iter().zip(&line) {
            assert!((a - b).abs() < 1e-4);
        }
        let sway: Vec<f32> = (0..200).map(|i| (i as f32 * 0.5).sin()).collect();
        let s = gaussian_smooth(&sway, 8.0);
        assert!(s[20..180].iter().all(|v| v.abs() < 0.01));
    }
}
