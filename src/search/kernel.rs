//! The kernels: 16 lanes at a time, the weighted squared distances of a block's 16 frames to
//! a query ([`Kernel::block_costs`]) and the lower bounds of the distance to 16 sibling boxes
//! ([`Kernel::box_bounds`]), each with an early exit once every lane is worse than the best
//! cost so far.
//!
//! One interface, several instruction-set implementations chosen at run time (tantivy's
//! pattern): `Avx512` (AVX-512F, one 16-lane register per dimension), `Avx2` (AVX2 + FMA +
//! F16C, two 8-lane registers), `Sse2` (through `wide`, the baseline of every x86-64 CPU) and
//! `Scalar`, the reference. [`Kernel::best`] picks the fastest available one once and caches
//! it. The same test suite runs against every implementation the machine has.
//!
//! `Scalar` and `Sse2` compute `acc + m·d²` unfused, one accumulator, and give identical
//! costs; the vector kernels fuse and keep two accumulators, so their costs can differ in the
//! last bits, never in the search's logic (brute force and the pruned search of one query use
//! the same kernel, so their costs are bit-identical).

use std::sync::atomic::{AtomicU8, Ordering};

use half::f16;
use wide::f32x8;

/// Frames per block (the kernel's unit of work).
pub const BLOCK: usize = crate::db::format::BLOCK;

/// The dimensions a query scores, with its value and multiplier for each (dimensions with
/// multiplier 0 are left out). Built once per query.
#[derive(Debug, Clone, Default)]
pub struct ActiveDims {
    dims: Vec<u32>,
    query: Vec<f32>,
    multiplier: Vec<f32>,
    /// The largest entry of `dims` (so a kernel checks its reads once per block).
    max_dim: u32,
    /// The multipliers and spreads `dims` was ordered for by [`ActiveDims::set`], valid
    /// while `ordered` (any other way of filling clears it).
    ordered_for: (Vec<f32>, Vec<f32>),
    ordered: bool,
}

impl ActiveDims {
    /// Room for `dims` dimensions (so filling never allocates).
    pub fn with_capacity(dims: usize) -> ActiveDims {
        ActiveDims {
            dims: Vec::with_capacity(dims),
            query: Vec::with_capacity(dims),
            multiplier: Vec::with_capacity(dims),
            max_dim: 0,
            ordered_for: (Vec::with_capacity(dims), Vec::with_capacity(dims)),
            ordered: false,
        }
    }

    /// Fills from a query and multipliers (reusing the allocation), most telling
    /// dimensions first: ordered by `multiplier × spread²` (`spread` per dimension, e.g. the
    /// group weight folded into the features), so the early exit comes sooner. Every search
    /// of a query orders its dimensions the same way, so costs are bit-identical.
    pub fn set(&mut self, query: &[f32], multipliers: &[f32], spread: &[f32]) {
        // The order depends only on the multipliers and spreads: kept from the last call
        // when they are the same (a frame loop's queries mostly share them).
        if !self.ordered || self.ordered_for.0 != multipliers || self.ordered_for.1 != spread {
            self.ordered = true;
            self.ordered_for.0.clear();
            self.ordered_for.0.extend_from_slice(multipliers);
            self.ordered_for.1.clear();
            self.ordered_for.1.extend_from_slice(spread);
            self.dims.clear();
            for (d, &m) in multipliers.iter().enumerate() {
                if m > 0.0 {
                    self.dims.push(d as u32);
                }
            }
            let key = |d: u32| {
                let s = spread.get(d as usize).copied().unwrap_or(1.0);
                multipliers[d as usize] * s * s
            };
            // A total order (ties by index), so the unstable sort is deterministic.
            self.dims
                .sort_unstable_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
        }
        self.query.clear();
        self.multiplier.clear();
        for &d in &self.dims {
            self.query.push(query[d as usize]);
            self.multiplier.push(multipliers[d as usize]);
        }
        self.max_dim = self.dims.iter().copied().max().unwrap_or(0);
    }

    /// The same dimensions, values and order as `from`, with dimension `d` renamed
    /// `position[d]` (for data stored in another dimension order).
    pub fn remap(&mut self, from: &ActiveDims, position: &[u32]) {
        self.ordered = false;
        self.dims.clear();
        self.dims
            .extend(from.dims.iter().map(|&d| position[d as usize]));
        self.query.clone_from(&from.query);
        self.multiplier.clone_from(&from.multiplier);
        self.max_dim = self.dims.iter().copied().max().unwrap_or(0);
    }

    /// Dimensions `0..values.len()` with these values and multiplier 1 (a query in
    /// principal-axis coordinates).
    pub fn set_unit(&mut self, values: &[f32]) {
        self.ordered = false;
        self.dims.clear();
        self.dims.extend(0..values.len() as u32);
        self.query.clear();
        self.query.extend_from_slice(values);
        self.multiplier.clear();
        self.multiplier.resize(values.len(), 1.0);
        self.max_dim = values.len().saturating_sub(1) as u32;
    }

    /// Dimension indices, most telling first.
    pub fn dims(&self) -> &[u32] {
        &self.dims
    }

    /// Query value per active dimension.
    pub fn query(&self) -> &[f32] {
        &self.query
    }

    /// Multiplier per active dimension.
    pub fn multipliers(&self) -> &[f32] {
        &self.multiplier
    }

    /// The largest dimension index (0 when empty).
    pub fn max_dim(&self) -> usize {
        self.max_dim as usize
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
    /// AVX2 with fused multiply-add (and F16C for half-precision boxes).
    Avx2,
    /// AVX-512F with fused multiply-add.
    Avx512,
}

static CHOSEN: AtomicU8 = AtomicU8::new(u8::MAX);

impl Kernel {
    /// Every implementation, fastest first (measured: see docs/performance.md).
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
                    && std::arch::is_x86_feature_detected!("f16c")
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
        let data = Data {
            points: features,
            lo: &[],
            hi: &[],
        };
        let base = block
            .checked_mul(strides.block)
            .expect("the block's start fits in memory");
        self.lanes::<false>(data, base, strides.dim, active, bound, out)
    }

    /// Lower bounds of the distance to 16 boxes into `out`: per dimension, the gap between
    /// the query and the box (0 inside it), squared and weighted. Box `i`'s dimension `d`
    /// spans `lo[base + 16·d + i] ..= hi[base + 16·d + i]` (an index level's group of 16
    /// siblings), in half precision (rounded outwards when built, so the bound stays a
    /// lower bound). An empty box (`lo = +∞`, `hi = −∞`) is infinitely far. Returns
    /// `false` (and leaves `out` partial) when every bound exceeds `bound`.
    ///
    /// # Panics
    /// If `lo` or `hi` does not hold the group.
    #[inline]
    pub fn box_bounds(
        self,
        lo: &[f16],
        hi: &[f16],
        base: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        let data = Data {
            points: &[],
            lo,
            hi,
        };
        self.lanes::<true>(data, base, BLOCK, active, bound, out)
    }

    /// Checks the reads once, then runs the implementation.
    #[inline]
    fn lanes<const BOXES: bool>(
        self,
        data: Data,
        base: usize,
        dim_stride: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        if active.is_empty() {
            out.fill(0.0);
            return 0.0 <= bound;
        }
        // Every read lies below the last one of the largest dimension: one check here lets
        // the vector kernels read without further checks (checked arithmetic, so a huge
        // stride cannot wrap around past it).
        let end = active
            .max_dim()
            .checked_mul(dim_stride)
            .and_then(|x| x.checked_add(base))
            .and_then(|x| x.checked_add(BLOCK))
            .expect("the lanes' offsets fit in memory");
        let len = if BOXES {
            data.lo.len().min(data.hi.len())
        } else {
            data.points.len()
        };
        assert!(end <= len, "the data holds every lane read");
        match self {
            Kernel::Scalar => scalar::<BOXES>(data, base, dim_stride, active, bound, out),
            Kernel::Sse2 => sse2::<BOXES>(data, base, dim_stride, active, bound, out),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 if self.is_available() => {
                // SAFETY: the CPU supports AVX2, FMA and F16C (checked just above), and
                // every read lies inside the data (asserted above).
                unsafe { x86::avx2::<BOXES>(data, base, dim_stride, active, bound, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 if self.is_available() => {
                // SAFETY: the CPU supports AVX-512F (checked just above), and every read
                // lies inside the data (asserted above).
                unsafe { x86::avx512::<BOXES>(data, base, dim_stride, active, bound, out) }
            }
            _ => sse2::<BOXES>(data, base, dim_stride, active, bound, out),
        }
    }
}

/// What the 16 lanes of a kernel measure the distance to: points (`points`, the frames'
/// feature values) or boxes (`lo` and `hi`); the other slices are empty.
#[derive(Debug, Clone, Copy)]
struct Data<'a> {
    points: &'a [f32],
    lo: &'a [f16],
    hi: &'a [f16],
}

/// How often (in dimensions) the kernels test for the early exit.
const EXIT_EVERY: usize = 4;
// The vector kernels take dimensions in pairs (one per accumulator) and test between pairs.
const _: () = assert!(EXIT_EVERY.is_multiple_of(2));

/// Where a block's values of each dimension start: `d·dim + b·block`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Strides {
    /// Distance between dimensions.
    pub dim: usize,
    /// Distance between blocks.
    pub block: usize,
}

/// The 16 lanes of one dimension starting at `at`.
#[inline(always)]
fn lanes16(v: &[f32], at: usize) -> &[f32; BLOCK] {
    v[at..at + BLOCK].try_into().expect("16 lanes")
}

/// The 16 lanes of one dimension of half-precision boxes, widened.
#[inline(always)]
fn lanes16_wide(v: &[f16], at: usize) -> [f32; BLOCK] {
    use half::slice::HalfFloatSliceExt;
    let mut out = [0.0f32; BLOCK];
    v[at..at + BLOCK].convert_to_f32_slice(&mut out);
    out
}

fn scalar<const BOXES: bool>(
    data: Data,
    base: usize,
    dim_stride: usize,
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
        let at = base + d as usize * dim_stride;
        if BOXES {
            let (lo, hi) = (lanes16_wide(data.lo, at), lanes16_wide(data.hi, at));
            for ((sum, &lo), &hi) in acc.iter_mut().zip(&lo).zip(&hi) {
                let g = (lo - q).max(q - hi).max(0.0);
                *sum += m * (g * g);
            }
        } else {
            for (sum, &x) in acc.iter_mut().zip(lanes16(data.points, at)) {
                let g = x - q;
                *sum += m * (g * g);
            }
        }
        if k % EXIT_EVERY == EXIT_EVERY - 1 && acc.iter().all(|&a| a > bound) {
            return false;
        }
    }
    *out = acc;
    acc.iter().any(|&a| a <= bound)
}

fn sse2<const BOXES: bool>(
    data: Data,
    base: usize,
    dim_stride: usize,
    active: &ActiveDims,
    bound: f32,
    out: &mut [f32; BLOCK],
) -> bool {
    let load = |v: &[f32; BLOCK]| -> (f32x8, f32x8) {
        let (lo, hi) = v.split_at(8);
        (
            f32x8::from(<[f32; 8]>::try_from(lo).expect("8")),
            f32x8::from(<[f32; 8]>::try_from(hi).expect("8")),
        )
    };
    let mut a0 = f32x8::ZERO;
    let mut a1 = f32x8::ZERO;
    let limit = f32x8::splat(bound);
    for (k, ((&d, &q), &m)) in active
        .dims
        .iter()
        .zip(&active.query)
        .zip(&active.multiplier)
        .enumerate()
    {
        let at = base + d as usize * dim_stride;
        let qv = f32x8::splat(q);
        let mv = f32x8::splat(m);
        let (d0, d1) = if BOXES {
            let (l0, l1) = load(&lanes16_wide(data.lo, at));
            let (h0, h1) = load(&lanes16_wide(data.hi, at));
            (
                (l0 - qv).max(qv - h0).max(f32x8::ZERO),
                (l1 - qv).max(qv - h1).max(f32x8::ZERO),
            )
        } else {
            let (x0, x1) = load(lanes16(data.points, at));
            (x0 - qv, x1 - qv)
        };
        a0 += mv * (d0 * d0);
        a1 += mv * (d1 * d1);
        if k % EXIT_EVERY == EXIT_EVERY - 1 && !(a0.simd_le(limit) | a1.simd_le(limit)).any() {
            return false;
        }
    }
    out[..8].copy_from_slice(&a0.to_array());
    out[8..].copy_from_slice(&a1.to_array());
    (a0.simd_le(limit) | a1.simd_le(limit)).any()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The vector kernels. Each keeps two accumulators (even and odd dimensions), so
    //! consecutive fused multiply-adds do not wait on each other, and adds them at every
    //! early-exit test and at the end (brute force and the pruned search call the same
    //! kernel, so their costs stay bit-identical).
    use std::arch::x86_64::*;

    use super::{ActiveDims, BLOCK, Data, EXIT_EVERY};

    /// # Safety
    /// The CPU must support AVX2, FMA and F16C, and every lane read (`base + d·dim_stride + 0..16`
    /// for every active `d`) must lie inside the data.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub(super) unsafe fn avx2<const BOXES: bool>(
        data: Data,
        base: usize,
        dim_stride: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        let zero = _mm256_setzero_ps();
        let limit = _mm256_set1_ps(bound);
        let n = active.dims.len();
        // Adds active dimension `k`'s weighted squared distance to `lo` (lanes 0..8) and
        // `hi` (lanes 8..16).
        macro_rules! accumulate {
            ($k:expr, $lo:ident, $hi:ident) => {{
                let k = $k;
                // SAFETY: `k < n`, the length of all three vectors.
                let (d, q, m) = unsafe {
                    (
                        *active.dims.get_unchecked(k) as usize,
                        *active.query.get_unchecked(k),
                        *active.multiplier.get_unchecked(k),
                    )
                };
                let at = base + d * dim_stride;
                let qv = _mm256_set1_ps(q);
                let mv = _mm256_set1_ps(m);
                // SAFETY: `at + 8·h + 8 ≤ base + max_dim·dim_stride + 16`, inside the data
                // (the caller's contract); unaligned loads.
                let gap = |h: usize| unsafe {
                    if BOXES {
                        let l = _mm256_cvtph_ps(_mm_loadu_si128(
                            data.lo.as_ptr().add(at + 8 * h).cast(),
                        ));
                        let u = _mm256_cvtph_ps(_mm_loadu_si128(
                            data.hi.as_ptr().add(at + 8 * h).cast(),
                        ));
                        _mm256_max_ps(
                            _mm256_max_ps(_mm256_sub_ps(l, qv), _mm256_sub_ps(qv, u)),
                            zero,
                        )
                    } else {
                        _mm256_sub_ps(_mm256_loadu_ps(data.points.as_ptr().add(at + 8 * h)), qv)
                    }
                };
                let (g0, g1) = (gap(0), gap(1));
                $lo = _mm256_fmadd_ps(mv, _mm256_mul_ps(g0, g0), $lo);
                $hi = _mm256_fmadd_ps(mv, _mm256_mul_ps(g1, g1), $hi);
            }};
        }
        // Even dimensions into `e*`, odd into `o*`; lanes 0..8 in `*0`, 8..16 in `*1`.
        let (mut e0, mut e1, mut o0, mut o1) = (zero, zero, zero, zero);
        let mut k = 0;
        while k + 2 <= n {
            accumulate!(k, e0, e1);
            accumulate!(k + 1, o0, o1);
            k += 2;
            if k % EXIT_EVERY == 0 {
                let le = _mm256_or_ps(
                    _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_add_ps(e0, o0), limit),
                    _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_add_ps(e1, o1), limit),
                );
                if _mm256_movemask_ps(le) == 0 {
                    return false;
                }
            }
        }
        if k < n {
            accumulate!(k, e0, e1);
        }
        let s0 = _mm256_add_ps(e0, o0);
        let s1 = _mm256_add_ps(e1, o1);
        // SAFETY: `out` holds 16 floats; unaligned stores.
        unsafe {
            _mm256_storeu_ps(out.as_mut_ptr(), s0);
            _mm256_storeu_ps(out.as_mut_ptr().add(8), s1);
        }
        let le = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LE_OQ>(s0, limit),
            _mm256_cmp_ps::<_CMP_LE_OQ>(s1, limit),
        );
        _mm256_movemask_ps(le) != 0
    }

    /// # Safety
    /// The CPU must support AVX-512F, and every lane read (`base + d·dim_stride + 0..16` for
    /// every active `d`) must lie inside the data.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn avx512<const BOXES: bool>(
        data: Data,
        base: usize,
        dim_stride: usize,
        active: &ActiveDims,
        bound: f32,
        out: &mut [f32; BLOCK],
    ) -> bool {
        let zero = _mm512_setzero_ps();
        let limit = _mm512_set1_ps(bound);
        let n = active.dims.len();
        // Adds active dimension `k`'s weighted squared distance to `acc`.
        macro_rules! accumulate {
            ($k:expr, $acc:ident) => {{
                let k = $k;
                // SAFETY: `k < n`, the length of all three vectors.
                let (d, q, m) = unsafe {
                    (
                        *active.dims.get_unchecked(k) as usize,
                        *active.query.get_unchecked(k),
                        *active.multiplier.get_unchecked(k),
                    )
                };
                let at = base + d * dim_stride;
                let qv = _mm512_set1_ps(q);
                // SAFETY: `at + 16 ≤ base + max_dim·dim_stride + 16`, inside the data (the
                // caller's contract); unaligned loads.
                let g = unsafe {
                    if BOXES {
                        let l =
                            _mm512_cvtph_ps(_mm256_loadu_si256(data.lo.as_ptr().add(at).cast()));
                        let u =
                            _mm512_cvtph_ps(_mm256_loadu_si256(data.hi.as_ptr().add(at).cast()));
                        _mm512_max_ps(
                            _mm512_max_ps(_mm512_sub_ps(l, qv), _mm512_sub_ps(qv, u)),
                            zero,
                        )
                    } else {
                        _mm512_sub_ps(_mm512_loadu_ps(data.points.as_ptr().add(at)), qv)
                    }
                };
                $acc = _mm512_fmadd_ps(_mm512_set1_ps(m), _mm512_mul_ps(g, g), $acc);
            }};
        }
        // Even dimensions into `a0`, odd into `a1`, in registers.
        let (mut a0, mut a1) = (zero, zero);
        let mut k = 0;
        while k + 2 <= n {
            accumulate!(k, a0);
            accumulate!(k + 1, a1);
            k += 2;
            if k % EXIT_EVERY == 0
                && _mm512_cmp_ps_mask::<_CMP_LE_OQ>(_mm512_add_ps(a0, a1), limit) == 0
            {
                return false;
            }
        }
        if k < n {
            accumulate!(k, a0);
        }
        let sum = _mm512_add_ps(a0, a1);
        // SAFETY: `out` holds 16 floats; unaligned store.
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), sum) };
        _mm512_cmp_ps_mask::<_CMP_LE_OQ>(sum, limit) != 0
    }
}
