//! The KD-tree order of the index's slots.

use crate::db::format::{BLOCK, FANOUT};

/// Orders `slots` (the frames of slots `offset..offset + slots.len()`, `offset` a multiple
/// of 16) by recursive splits on the dimension of largest weighted spread, so every 16
/// consecutive slots form a leaf. Every split falls on a multiple of the largest node
/// capacity (16, 256, 4096, … slots) found strictly inside the range, nearest its middle:
/// then every node of the fixed 16-ary level structure that the range covers is one
/// subtree, and its box as tight as the split allows.
pub(super) fn kd_order(
    slots: &mut [u32],
    offset: usize,
    features: &[f32],
    padded: usize,
    weights: &[f32],
) {
    let n = slots.len();
    if n <= BLOCK {
        return;
    }
    let dims = weights.len();
    // Dimension of largest weighted spread over this range.
    let mut best = (0usize, -1.0f32);
    for d in 0..dims {
        if weights[d] <= 0.0 {
            continue;
        }
        let col = &features[d * padded..];
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &f in slots.iter() {
            let v = col[f as usize];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let spread = (hi - lo) * weights[d].sqrt();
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
    let col = &features[best.0 * padded..];
    slots.select_nth_unstable_by(mid, |&a, &b| {
        col[a as usize].total_cmp(&col[b as usize]).then(a.cmp(&b))
    });
    let (left, right) = slots.split_at_mut(mid);
    kd_order(left, start, features, padded, weights);
    kd_order(right, split, features, padded, weights);
}

/// Slot order of the KD-tree layout: every frame in KD order (split on `features`,
/// column-major `dims × padded`, weighted by `weights`), padded with `u32::MAX` to `padded`.
pub(super) fn kd_slots(
    frames: usize,
    padded: usize,
    features: &[f32],
    weights: &[f32],
) -> Vec<u32> {
    let mut order: Vec<u32> = (0..frames as u32).collect();
    kd_order(&mut order, 0, features, padded, weights);
    order.resize(padded, u32::MAX);
    order
}
