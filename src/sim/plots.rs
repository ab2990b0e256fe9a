//! SVG plots: footsteps against the paths seen from above, and a frame-time histogram
//! against the budget.

use std::fmt::Write as _;
use std::path::Path as FsPath;

use crate::error::{Error, Result};

use super::Recording;

const FOOT_COLOURS: [&str; 4] = ["#1976d2", "#d32f2f", "#388e3c", "#f57c00"];

/// Top-down footsteps (landed: dots; predicted at lift-off: crosses joined to the landing)
/// against the paths (+Z up the page, +X to the right).
pub fn footsteps_svg(path: &FsPath, rec: &Recording, title: &str) -> Result<()> {
    let mut pts: Vec<(f32, f32)> = rec.paths.iter().flatten().map(|p| (p.x, p.z)).collect();
    pts.extend(rec.footsteps.iter().map(|s| (s.3.x, s.3.z)));
    let (mut x0, mut x1, mut z0, mut z1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for (x, z) in pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        z0 = z0.min(*z);
        z1 = z1.max(*z);
    }
    if x0 > x1 {
        (x0, x1, z0, z1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.5;
    let (w, h) = (x1 - x0 + 2.0 * pad, z1 - z0 + 2.0 * pad);
    let scale = (900.0 / w.max(h)).min(200.0);
    let (pw, ph) = (w * scale, h * scale + 30.0);
    let sx = |x: f32| (x - x0 + pad) * scale;
    let sz = |z: f32| 30.0 + (z1 + pad - z) * scale;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{pw:.0}" height="{ph:.0}" viewBox="0 0 {pw:.0} {ph:.0}" font-family="sans-serif" font-size="13"><rect width="100%" height="100%" fill="white"/><text x="8" y="20">{title} — footsteps from above (dots landed, crosses predicted at lift-off)</text>"#
    );
    for p in &rec.paths {
        let d: Vec<String> = p
            .iter()
            .map(|v| format!("{:.1},{:.1}", sx(v.x), sz(v.z)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#9e9e9e" stroke-width="2" stroke-dasharray="6 4"/>"##,
            d.join(" ")
        );
    }
    for (_, foot, _, landed, predicted, _) in &rec.footsteps {
        let col = FOOT_COLOURS[foot % FOOT_COLOURS.len()];
        if predicted.is_finite() {
            let (px, pz) = (sx(predicted.x), sz(predicted.z));
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{px:.1}" y2="{pz:.1}" stroke="{col}" stroke-width="1"/><path d="M{:.1},{:.1}l6,6m0,-6l-6,6" stroke="{col}" stroke-width="1.5"/>"#,
                sx(landed.x),
                sz(landed.z),
                px - 3.0,
                pz - 3.0
            );
        }
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="4" fill="{col}" fill-opacity="0.8"/>"#,
            sx(landed.x),
            sz(landed.z)
        );
    }
    s.push_str("</svg>\n");
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}

/// A histogram of frame times (milliseconds) with the budget marked.
pub fn frame_time_svg(path: &FsPath, times_ms: &[f64], budget_ms: f64, title: &str) -> Result<()> {
    let (w, h, left, bottom) = (760.0, 320.0, 60.0, 40.0);
    let max = times_ms
        .iter()
        .copied()
        .fold(budget_ms * 1.2, f64::max)
        .max(1e-3);
    let bins = 60usize;
    let mut count = vec![0usize; bins];
    for &t in times_ms {
        let b = ((t / max) * bins as f64).floor() as usize;
        count[b.min(bins - 1)] += 1;
    }
    let peak = count.iter().copied().max().unwrap_or(1).max(1) as f64;
    let bw = (w - left - 20.0) / bins as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="8" y="18">{title}</text>"#
    );
    for (i, &c) in count.iter().enumerate() {
        let bh = (h - bottom - 30.0) * c as f64 / peak;
        let x = left + i as f64 * bw;
        let over = (i as f64 + 0.5) / bins as f64 * max > budget_ms;
        let _ = writeln!(
            s,
            r#"<rect x="{x:.1}" y="{:.1}" width="{:.1}" height="{bh:.1}" fill="{}"/>"#,
            h - bottom - bh,
            bw - 1.0,
            if over { "#e57373" } else { "#64b5f6" }
        );
    }
    let bx = left + budget_ms / max * (w - left - 20.0);
    let _ = writeln!(
        s,
        r##"<line x1="{bx:.1}" y1="28" x2="{bx:.1}" y2="{:.1}" stroke="#c62828" stroke-width="2" stroke-dasharray="5 3"/><text x="{:.1}" y="40" fill="#c62828">budget {budget_ms:.2} ms</text>"##,
        h - bottom,
        bx + 4.0
    );
    let _ = writeln!(
        s,
        r##"<line x1="{left}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333"/>"##,
        h - bottom,
        w - 20.0,
        h - bottom
    );
    for k in 0..=5 {
        let v = max * k as f64 / 5.0;
        let x = left + v / max * (w - left - 20.0);
        let _ = writeln!(
            s,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{v:.2}</text>"#,
            h - bottom + 16.0
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">frame time, ms ({} frames)</text>"#,
        (w + left) / 2.0,
        h - 6.0,
        times_ms.len()
    );
    s.push_str("</svg>\n");
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}
