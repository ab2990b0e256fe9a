//! Principal axes of the enabled feature dimensions (for the index's rotated boxes).

use rayon::prelude::*;

use super::build::IndexInput;
use super::rotate;

/// Eigenvectors (rows, by descending eigenvalue) of a symmetric `k × k` matrix, by cyclic
/// Jacobi rotations.
fn symmetric_eigenvectors(mut a: Vec<f64>, k: usize) -> Vec<f64> {
    let mut v = vec![0.0f64; k * k];
    for i in 0..k {
        v[i * k + i] = 1.0;
    }
    // A matrix that is not finite (features of a damaged database: the runtime refuses such
    // a database, but the index may be built first) has no axes: keep the identity rather
    // than run every sweep on NaN.
    if a.iter().any(|x| !x.is_finite()) {
        return v;
    }
    let trace: f64 = (0..k).map(|i| a[i * k + i].abs()).sum::<f64>().max(1e-300);
    for _ in 0..64 {
        let off: f64 = (0..k)
            .flat_map(|p| (p + 1..k).map(move |q| (p, q)))
            .map(|(p, q)| a[p * k + q] * a[p * k + q])
            .sum();
        if off < 1e-24 * trace * trace {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[p * k + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * k + q] - a[p * k + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for r in 0..k {
                    let (arp, arq) = (a[r * k + p], a[r * k + q]);
                    a[r * k + p] = c * arp - s * arq;
                    a[r * k + q] = s * arp + c * arq;
                }
                for r in 0..k {
                    let (apr, aqr) = (a[p * k + r], a[q * k + r]);
                    a[p * k + r] = c * apr - s * aqr;
                    a[q * k + r] = s * apr + c * aqr;
                }
                for r in 0..k {
                    let (vrp, vrq) = (v[r * k + p], v[r * k + q]);
                    v[r * k + p] = c * vrp - s * vrq;
                    v[r * k + q] = s * vrp + c * vrq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| a[j * k + j].total_cmp(&a[i * k + i]));
    let mut rows = vec![0.0f64; k * k];
    for (r, &i) in order.iter().enumerate() {
        for c in 0..k {
            rows[r * k + c] = v[c * k + i];
        }
    }
    rows
}

/// Enabled dimensions, rotation (`k × k`), the multipliers it is for, and every frame's
/// rotated coordinates (frame-major: frame `f`'s `k` coordinates at `f·k`).
pub(super) type Axes = (Vec<u32>, Vec<f32>, Vec<f32>, Vec<f32>);

/// The principal axes of the enabled dimensions and every frame's rotated coordinates;
/// `None` unless at least two dimensions are enabled and every multiplier is 0 or 1.
pub(super) fn principal_axes(input: &IndexInput) -> Option<Axes> {
    let m = input.multipliers.to_vec();
    let dims: Vec<u32> = (0..input.dims as u32)
        .filter(|&d| m[d as usize] == 1.0)
        .collect();
    if dims.len() < 2 || m.iter().any(|&x| x != 0.0 && x != 1.0) {
        return None;
    }
    let k = dims.len();
    let frames = input.frames;
    let padded = input.padded;
    let cols: Vec<&[f32]> = dims.iter().map(|&d| input.column(d as usize)).collect();
    let step = frames.div_ceil(100_000).max(1);
    let samples: Vec<usize> = (0..frames).step_by(step).collect();
    let n = samples.len() as f64;
    let mean: Vec<f64> = cols
        .iter()
        .map(|c| samples.iter().map(|&f| c[f] as f64).sum::<f64>() / n)
        .collect();
    // Partial sums over fixed chunks of samples, in parallel, added in chunk order: the
    // same bits on any number of threads.
    let partials: Vec<Vec<f64>> = samples
        .par_chunks(4096)
        .map(|chunk| {
            let mut cov = vec![0.0f64; k * k];
            let mut x = vec![0.0f64; k];
            for &f in chunk {
                for i in 0..k {
                    x[i] = cols[i][f] as f64 - mean[i];
                }
                for i in 0..k {
                    for j in i..k {
                        cov[i * k + j] += x[i] * x[j];
                    }
                }
            }
            cov
        })
        .collect();
    let mut cov = vec![0.0f64; k * k];
    for p in &partials {
        for (c, v) in cov.iter_mut().zip(p) {
            *c += v;
        }
    }
    for i in 0..k {
        for j in 0..i {
            cov[i * k + j] = cov[j * k + i];
        }
    }
    let rot64 = symmetric_eigenvectors(cov, k);
    let rotation: Vec<f32> = (0..k * k)
        .map(|at| rot64[(at % k) * k + at / k] as f32)
        .collect();
    // Frame by frame in parallel, with the function queries are rotated with (so frames
    // and queries round alike); frame-major, so a frame's coordinates are contiguous.
    let mut rotated = vec![0.0f32; k * padded];
    rotated[..k * frames]
        .par_chunks_mut(k)
        .enumerate()
        .for_each(|(f, out)| rotate(&rotation, k, |j| cols[j][f], out));
    Some((dims, rotation, m, rotated))
}

#[cfg(test)]
mod tests {
    use super::symmetric_eigenvectors;

    #[test]
    fn eigenvectors_diagonalise_and_a_matrix_that_is_not_finite_keeps_the_identity() {
        // [[2, 1], [1, 2]]: eigenvalues 3 (axis (1, 1)/√2) and 1 (axis (1, −1)/√2).
        let rows = symmetric_eigenvectors(vec![2.0, 1.0, 1.0, 2.0], 2);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((rows[0].abs() - h).abs() < 1e-12 && (rows[1].abs() - h).abs() < 1e-12);
        assert!(
            rows[0] * rows[1] > 0.0,
            "the first axis is the larger eigenvalue's"
        );
        assert!(rows[2] * rows[3] < 0.0);
        for bad in [f64::NAN, f64::INFINITY] {
            let rows = symmetric_eigenvectors(vec![2.0, bad, bad, 2.0], 2);
            assert_eq!(rows, vec![1.0, 0.0, 0.0, 1.0]);
        }
    }
}
