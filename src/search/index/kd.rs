//! The KD-tree order of the index's slots.

use crate::db::format::{BLOCK, FANOUT};

/// Ranges of at least this many slots split their halves across threads.
const PARALLEL_SLOTS: usize = 1 << 14;

/// Orders `slots` (the frames of slots `offset..offset + slots.len()`, `offset` a multiple
/// of 16) by recursive splits on the dimension of largest weighted spread, so every 16
/// consecutive slots form a leaf. Every split falls on a multiple of the largest node
/// capacity (16, 256, 4096, … slots) found strictly inside the range, nearest its middle:
/// then every node of the fixed 16-ary level structure that the range covers is one
/// subtree, and its box as tight as the split allows.
fn kd_order(slots: &mut [u32], offset: usize, points: &[f32], weights: &[f32]) {
    let n = slots.len();
    if n <= BLOCK {
        return;
    }
    let k = weights.len();
    // Dimension of largest weighted spread over this range (a frame's coordinates are
    // contiguous: one pass over the frames).
    let (mut lo, mut hi) = (vec![f32::INFINITY; k], vec![f32::NEG_INFINITY; k]);
    for &f in slots.iter() {
        let p = &points[f as usize * k..(f as usize + 1) * k];
        for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(p) {
            *l = l.min(v);
            *h = h.max(v);
        }
    }
    let mut best = (0usize, -1.0f32);
    for d in 0..k {
        let spread = (hi[d] - lo[d]) * weights[d].sqrt();
        if spread > best.1 {
            best = (d, spread);
        }
    }
    let (start, end) = (offset, offset + n);
    // Largest capacity with a multiple strictly inside (start, end); 16 always has one.
    let inside = |unit: usize| (end - 1) / unit * unit > start;
    let mut unit = BLOCK;
    while inside(unit * FANOUT) {
        unit *= FANOUT;
    }
    let first = start.div_ceil(unit) * unit;
    let first = if first == start { start + unit } else { first };
    let last = (end - 1) / unit * unit;
    let split = ((start + n / 2 + unit / 2) / unit * unit).clamp(first, last);
    let mid = split - start;
    let at = |f: u32| points[f as usize * k + best.0];
    slots.select_nth_unstable_by(mid, |&a, &b| at(a).total_cmp(&at(b)).then(a.cmp(&b)));
    let (left, right) = slots.split_at_mut(mid);
    if n >= PARALLEL_SLOTS {
        // The halves are independent: the order is the same on any number of threads.
        rayon::join(
            || kd_order(left, start, points, weights),
            || kd_order(right, split, points, weights),
        );
    } else {
        kd_order(left, start, points, weights);
        kd_order(right, split, points, weights);
    }
}

/// Slot order of the KD-tree layout: every frame in KD order, split on `points`
/// (frame-major: frame `f`'s `weights.len()` coordinates at `f·weights.len()`, each scaled
/// by its positive weight), padded with `u32::MAX` to `padded`. Without coordinates, the
/// frames keep their order.
pub(super) fn kd_slots(frames: usize, padded: usize, points: &[f32], weights: &[f32]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..frames as u32).collect();
    if !weights.is_empty() {
        kd_order(&mut order, 0, points, weights);
    }
    order.resize(padded, u32::MAX);
    order
}
