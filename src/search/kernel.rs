//! The scoring kernel: weighted squared distances of the 16 frames of one block to a query,
//! over the database's column-major feature matrix, with an early exit once every frame is
//! worse than the best cost so far.
//!
//! One interface, several instruction-set implementations chosen at run time (tantivy's
//! pattern): `Avx512` (AVX-512F, one 16-lane register per dimension), `Avx2` (AVX2 + FMA, two
//! 8-lane registers), `Sse2` (through `wide`, the baseline of every x86-64 CPU) and `Scalar`,
//! the reference. [`Kernel::best`] picks the fastest available one once and caches it. The
//! same test suite runs against every implementation the machine has.
//!
//! `Scalar` and `Sse2` compute `acc + m·d²` unfused and give identical costs; the FMA kernels
//! round once less, so their costs can differ in the last bit, never in the search's logic.

use std::sync::atomic::{AtomicU8, Ordering};

use wide::f32x8;

/// Frames per block (the kernel's unit of work).
pub const BLOCK: usize = crate::db::format::BLOCK;

/// The dimensions a query scores, with its value and multiplier for each (dimensions with
/// multiplier 0 are left out). Built once per query.
#[derive(Debug, Clone, Default)]
pub struct ActiveDims {
    /// Dimension indices.
    pub dims: Vec<u32>,
    /// Query value per active dimension.
    pub query: Vec<f32>,
    /// Multiplier per active dimension.
    pub multiplier: Vec<f32>,
}

impl ActiveDims {
    /// Fills from a query and multipliers (reusing the allocation), most telling
    /// dimensions first: ordered by `multiplier × spread²` (`spread` per dimension, e.g. the
    /// group weight folded into the features), so the early exit comes sooner. Every search
    /// of a query orders its dimensions the same way, so costs are bit-identical.
    pub fn set(&mut self, query: &[f32], multipliers: &[f32], spread: &[f32]) {
        self.dims.clear();
        self.query.clear();
        self.multiplier.clear();
        for (d, &m) in multipliers.iter().enumerate() {
            if m > 0.0 {
                self.dims.push(d as u32);
            }
        }
        let key = |d: u32| {
            let s = spread.get(d as usize).copied().unwrap_or(1.0);
            multipliers[d as usize] * s * s
        };
        self.dims
            .sort_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
        for &d in &self.dims {
            self.query.push(query[d as usize]);
            self.multiplier.push(multipliers[d as usize]);
        }
    }

    /// Number of active dimensions.
    pub fn len(&self) -> usize {
        self.dims.len()
    }

    /// Whether no dimension is active.
    pub fn is_empty(&self) -> bool {
        self.dims.is_empty()
    }
}

/// An implementation of the block kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain Rust, one frame at a time per dimension: the reference.
    Scalar,
    /// `wide::f32x8` on SSE2.
    Sse2,
    /// AVX2 with fused multiply-add.
    Avx2,
    /// AVX-512F with fused multiply-add.
    Avx512,
}

static CHOSEN: AtomicU8 = AtomicU8::new(u8::MAX);

impl Kernel {
    /// Every implementation, fastest first (measured: see the README).
    pub const ALL: [Kernel; 4] = [Kernel::Avx512, Kernel::Avx2, Kernel::Sse2, Kernel::Scalar];

    /// Whether this CPU can run it.
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Sse2 => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => matches!(self, Kernel::Sse2),
        }
    }

    /// The implementations this CPU can run, fastest first.
    pub fn available() -> impl Iterator<Item = Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.is_available())
    }

    /// The fastest available implementation (chosen once).
    pub fn best() -> Kernel {
        let c = CHOSEN.load(Ordering::Relaxed);
        if let Some(k) = Kernel::ALL.get(c as usize) {
            return *k;
        }
        let k = Kernel::available().next().unwrap_or(Kernel::Scalar);
        let i = Kernel::ALL.iter().position(|x| *x == k).unwrap_or(3);
        CHOSEN.store(i as u8, Ordering::Relaxed);
        k
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Sse2 => "sse2",
            Kernel::Avx2 => "avx2+fma",
            Kernel::Avx512 => "avx512f",
        }
    }

    /// Costs of the 16 frames of `block` into `out`. Returns `false` (and leaves `out`
    /// partial) when it stopped early because every frame's cost exceeds `bound`.
    ///
    /// Value `i` of dimension `d` in block `b` is `features[d·dim_stride + b·block_stride + i]`:
    /// `(padded, 16)` for the database's column-major matrix, `(16, 16·dims)` for the
    /// index's block-major copy (each block's dimensions contiguous).
    ///
    /// # Panics
    /// If a dimension's column does not hold the block (a malformed `features` slice).
    #[inline]
    pub fn block_costs(
        self,
        features: &[f32],
        strides: Strides,
        block: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        match self {
            Kernel::Scalar => block_scalar(features, strides, block, active, bound, out),
            Kernel::Sse2 => block_sse2(features, strides, block, active, bound, out),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 if self.is_available() => {
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                unsafe { x86::block_avx2(features, strides, block, active, bound, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 if self.is_available() => {
                // SAFETY: the CPU supports AVX-512F (checked just above).
                unsafe { x86::block_avx512(features, strides, block, active, bound, out) }
            }
            _ => block_sse2(features, strides, block, active, bound, out),
        }
    }
}

/// How often (in dimensions) the kernels test for the early exit.
const EXIT_EVERY: usize = 4;

/// Where a block's values of each dimension start: `d·dim + b·block`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Strides {
    /// Distance between dimensions.
    pub dim: usize,
    /// Distance between blocks.
    pub block: usize,
}

#[inline]
fn column(features: &[f32], s: Strides, d: u32, block: usize) -> &[f32; BLOCK] {
    features[d as usize * s.dim + block * s.block..][..BLOCK]
        .try_into()
        .expect("a block is 16 values")
}

fn block_scalar(
    features: &[f32],
    strides: Strides,
    block: usize,
    active: &ActiveDims,
    bound: f32,
    out: &mut [f32; BLOCK],
) -> bool {
    let mut acc = [0.0f32; BLOCK];
    for (k, ((&d, &q), &m)) in active
        .dims
        .iter()
        .zip(&active.query)
        .zip(&active.multiplier)
        .enumerate()
    {
        let col = column(features, strides, d, block);
        for (a, &x) in acc.iter_mut().zip(col) {
            let diff = x - q;
            *a += m * (diff * diff);
        }
        if k % EXIT_EVERY == EXIT_EVERY - 1 && acc.iter().all(|&a| a > bound) {
            return false;
        }
    }
    *out = acc;
    acc.iter().any(|&a| a <= bound)
}

fn block_sse2(
    features: &[f32],
    strides: Strides,
    block: usize,
    active: &ActiveDims,
    bound: f32,
    out: &mut [f32; BLOCK],
) -> bool {
    let mut a0 = f32x8::ZERO;
    let mut a1 = f32x8::ZERO;
    let b = f32x8::splat(bound);
    for (k, ((&d, &q), &m)) in active
        .dims
        .iter()
        .zip(&active.query)
        .zip(&active.multiplier)
        .enumerate()
    {
        let col = column(features, strides, d, block);
        let (lo, hi) = col.split_at(8);
        let qv = f32x8::splat(q);
        let mv = f32x8::splat(m);
        let d0 = f32x8::from(<[f32; 8]>::try_from(lo).expect("8")) - qv;
        let d1 = f32x8::from(<[f32; 8]>::try_from(hi).expect("8")) - qv;
        a0 += mv * (d0 * d0);
        a1 += mv * (d1 * d1);
        if k % EXIT_EVERY == EXIT_EVERY - 1 && !(a0.simd_le(b) | a1.simd_le(b)).any() {
            return false;
        }
    }
    out[..8].copy_from_slice(&a0.to_array());
    out[8..].copy_from_slice(&a1.to_array());
    (a0.simd_le(b) | a1.simd_le(b)).any()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{ActiveDims, BLOCK, EXIT_EVERY, Strides, column};

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn load8(v: &[f32]) -> __m256 {
        assert!(v.len() >= 8);
        // SAFETY: `v` holds at least 8 floats (asserted); the load is unaligned.
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn block_avx2(
        features: &[f32],
        strides: Strides,
        block: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        let mut a0 = _mm256_setzero_ps();
        let mut a1 = _mm256_setzero_ps();
        let b = _mm256_set1_ps(bound);
        for (k, ((&d, &q), &m)) in active
            .dims
            .iter()
            .zip(&active.query)
            .zip(&active.multiplier)
            .enumerate()
        {
            let col = column(features, strides, d, block);
            let qv = _mm256_set1_ps(q);
            let mv = _mm256_set1_ps(m);
            let d0 = _mm256_sub_ps(load8(&col[..8]), qv);
            let d1 = _mm256_sub_ps(load8(&col[8..]), qv);
            a0 = _mm256_fmadd_ps(mv, _mm256_mul_ps(d0, d0), a0);
            a1 = _mm256_fmadd_ps(mv, _mm256_mul_ps(d1, d1), a1);
            if k % EXIT_EVERY == EXIT_EVERY - 1 {
                let le = _mm256_or_ps(
                    _mm256_cmp_ps::<_CMP_LE_OQ>(a0, b),
                    _mm256_cmp_ps::<_CMP_LE_OQ>(a1, b),
                );
                if _mm256_movemask_ps(le) == 0 {
                    return false;
                }
            }
        }
        let mut lo = [0.0f32; 8];
        let mut hi = [0.0f32; 8];
        // SAFETY: each array holds exactly 8 floats; unaligned stores.
        unsafe {
            _mm256_storeu_ps(lo.as_mut_ptr(), a0);
            _mm256_storeu_ps(hi.as_mut_ptr(), a1);
        }
        out[..8].copy_from_slice(&lo);
        out[8..].copy_from_slice(&hi);
        let le = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LE_OQ>(a0, b),
            _mm256_cmp_ps::<_CMP_LE_OQ>(a1, b),
        );
        _mm256_movemask_ps(le) != 0
    }

    /// # Safety
    /// The CPU must support AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block_avx512(
        features: &[f32],
        strides: Strides,
        block: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        let mut acc = _mm512_setzero_ps();
        let b = _mm512_set1_ps(bound);
        for (k, ((&d, &q), &m)) in active
            .dims
            .iter()
            .zip(&active.query)
            .zip(&active.multiplier)
            .enumerate()
        {
            let col = column(features, strides, d, block);
            // SAFETY: `col` holds exactly 16 floats; the load is unaligned.
            let x = unsafe { _mm512_loadu_ps(col.as_ptr()) };
            let diff = _mm512_sub_ps(x, _mm512_set1_ps(q));
            acc = _mm512_fmadd_ps(_mm512_set1_ps(m), _mm512_mul_ps(diff, diff), acc);
            if k % EXIT_EVERY == EXIT_EVERY - 1 && _mm512_cmp_ps_mask::<_CMP_LE_OQ>(acc, b) == 0 {
                return false;
            }
        }
        // SAFETY: `out` holds exactly 16 floats; unaligned store.
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), acc) };
        _mm512_cmp_ps_mask::<_CMP_LE_OQ>(acc, b) != 0
    }
}
