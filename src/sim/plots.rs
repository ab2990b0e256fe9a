//! SVG plots that read on their own: footsteps against the paths seen from above (axes in
//! metres, a scale bar, a legend), and a frame-time histogram (log time axis, counts,
//! percentiles marked, the budget line saying what budget it is).

use std::fmt::Write as _;
use std::path::Path as FsPath;

use crate::error::{Error, Result};

use super::Recording;

const FOOT_COLOURS: [&str; 4] = ["#1976d2", "#d32f2f", "#388e3c", "#f57c00"];

/// A tick spacing of 1, 2 or 5 × 10^k giving about `ticks` ticks over `range`.
pub fn nice_step(range: f64, ticks: f64) -> f64 {
    let raw = (range / ticks.max(1.0)).max(1e-12);
    let decade = 10f64.powf(raw.log10().floor());
    let m = raw / decade;
    decade
        * if m < 1.5 {
            1.0
        } else if m < 3.5 {
            2.0
        } else if m < 7.5 {
            5.0
        } else {
            10.0
        }
}

/// A top-down map of the ground plane: world (x, z) in metres to pixels, +Z up the page,
/// +X to the right (or to the left with `mirror_x`, so a character's left is on the left
/// when it walks up the page).
#[derive(Debug, Clone, Copy)]
pub struct Map {
    x0: f32,
    x1: f32,
    z0: f32,
    z1: f32,
    /// Pixels per metre.
    pub scale: f32,
    mirror_x: bool,
}

/// Margins around a map's plot area: left (z labels), top (title), right, bottom (x labels
/// and the legend).
const MAP_LEFT: f32 = 56.0;
const MAP_TOP: f32 = 30.0;
const MAP_RIGHT: f32 = 16.0;
const MAP_BOTTOM: f32 = 64.0;

impl Map {
    /// A map holding every finite point with `pad` metres around, at most `max_px` pixels
    /// across its plot area (and at most 400 pixels per metre).
    pub fn new(
        points: impl Iterator<Item = (f32, f32)>,
        pad: f32,
        max_px: f32,
        mirror_x: bool,
    ) -> Map {
        let (mut x0, mut x1, mut z0, mut z1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for (x, z) in points.filter(|p| p.0.is_finite() && p.1.is_finite()) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            z0 = z0.min(z);
            z1 = z1.max(z);
        }
        if x0 > x1 {
            (x0, x1, z0, z1) = (-1.0, 1.0, -1.0, 1.0);
        }
        let (x0, x1, z0, z1) = (x0 - pad, x1 + pad, z0 - pad, z1 + pad);
        let scale = (max_px / (x1 - x0).max(z1 - z0)).min(400.0);
        Map {
            x0,
            x1,
            z0,
            z1,
            scale,
            mirror_x,
        }
    }

    /// Width of the whole picture, pixels.
    pub fn width(&self) -> f32 {
        MAP_LEFT + (self.x1 - self.x0) * self.scale + MAP_RIGHT
    }

    /// Height of the whole picture, pixels.
    pub fn height(&self) -> f32 {
        MAP_TOP + (self.z1 - self.z0) * self.scale + MAP_BOTTOM
    }

    /// Pixel column of world `x`.
    pub fn px(&self, x: f32) -> f32 {
        MAP_LEFT
            + if self.mirror_x {
                self.x1 - x
            } else {
                x - self.x0
            } * self.scale
    }

    /// Pixel row of world `z`.
    pub fn pz(&self, z: f32) -> f32 {
        MAP_TOP + (self.z1 - z) * self.scale
    }

    /// The row of the legend, below the x labels.
    pub fn legend_y(&self) -> f32 {
        self.height() - 10.0
    }

    /// Opens the SVG: background, title, grid, axes with ticks in metres and a scale bar.
    pub fn begin(&self, s: &mut String, title: &str) {
        let (w, h) = (self.width(), self.height());
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="8" y="19" font-size="13">{}</text>"#,
            escape(title)
        );
        let (left, right) = (MAP_LEFT, w - MAP_RIGHT);
        let (top, bottom) = (MAP_TOP, h - MAP_BOTTOM);
        let step = nice_step(
            f64::from(self.x1 - self.x0).max(f64::from(self.z1 - self.z0)),
            8.0,
        ) as f32;
        let mut x = (self.x0 / step).ceil() * step;
        while x <= self.x1 {
            let p = self.px(x);
            let _ = writeln!(
                s,
                r##"<line x1="{p:.1}" y1="{top:.1}" x2="{p:.1}" y2="{bottom:.1}" stroke="#eeeeee"/><text x="{p:.1}" y="{:.1}" text-anchor="middle" fill="#555">{}</text>"##,
                bottom + 15.0,
                tick(x, step)
            );
            x += step;
        }
        let mut z = (self.z0 / step).ceil() * step;
        while z <= self.z1 {
            let p = self.pz(z);
            let _ = writeln!(
                s,
                r##"<line x1="{left:.1}" y1="{p:.1}" x2="{right:.1}" y2="{p:.1}" stroke="#eeeeee"/><text x="{:.1}" y="{:.1}" text-anchor="end" fill="#555">{}</text>"##,
                left - 5.0,
                p + 4.0,
                tick(z, step)
            );
            z += step;
        }
        let _ = writeln!(
            s,
            r##"<rect x="{left:.1}" y="{top:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#999"/><text x="{:.1}" y="{:.1}" text-anchor="middle" fill="#555">x, m{}</text><text x="14" y="{:.1}" text-anchor="middle" fill="#555" transform="rotate(-90 14 {:.1})">z, m (up the page)</text>"##,
            right - left,
            bottom - top,
            (left + right) / 2.0,
            bottom + 31.0,
            if self.mirror_x {
                " (increasing to the left)"
            } else {
                ""
            },
            (top + bottom) / 2.0,
            (top + bottom) / 2.0
        );
        // Scale bar: a round length about a fifth of the plot's width, at its top right.
        let len = nice_step(f64::from(self.x1 - self.x0), 5.0) as f32;
        let (bx1, by) = (right - 10.0, top + 14.0);
        let bx0 = bx1 - len * self.scale;
        let _ = writeln!(
            s,
            r##"<g stroke="#222" stroke-width="2"><line x1="{bx0:.1}" y1="{by:.1}" x2="{bx1:.1}" y2="{by:.1}"/><line x1="{bx0:.1}" y1="{:.1}" x2="{bx0:.1}" y2="{:.1}"/><line x1="{bx1:.1}" y1="{:.1}" x2="{bx1:.1}" y2="{:.1}"/></g><text x="{:.1}" y="{:.1}" text-anchor="middle">{} m</text>"##,
            by - 4.0,
            by + 4.0,
            by - 4.0,
            by + 4.0,
            (bx0 + bx1) / 2.0,
            by + 16.0,
            tick(len, len)
        );
    }
}

/// A tick label: as many decimals as the step needs.
fn tick(v: f32, step: f32) -> String {
    let decimals = (-(step.log10().floor())).max(0.0) as usize;
    let v = if v.abs() < step * 1e-3 { 0.0 } else { v };
    format!("{v:.decimals$}")
}

/// Text safe inside SVG.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Top-down footsteps against the paths: dots where feet landed, crosses (drawn over the
/// dots) where they were predicted to land at lift-off, joined to the landing.
pub fn footsteps_svg(path: &FsPath, rec: &Recording, title: &str) -> Result<()> {
    std::fs::write(path, footsteps_text(rec, title)).map_err(|e| Error::io(path, e))
}

fn footsteps_text(rec: &Recording, title: &str) -> String {
    let mut pts: Vec<(f32, f32)> = rec.paths.iter().flatten().map(|p| (p.x, p.z)).collect();
    pts.extend(rec.footsteps.iter().map(|s| (s.landed.x, s.landed.z)));
    let map = Map::new(pts.into_iter(), 0.5, 900.0, false);
    let mut s = String::new();
    map.begin(&mut s, &format!("{title}: footsteps from above"));
    for p in &rec.paths {
        let d: Vec<String> = p
            .iter()
            .map(|v| format!("{:.1},{:.1}", map.px(v.x), map.pz(v.z)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#9e9e9e" stroke-width="2" stroke-dasharray="6 4"/>"##,
            d.join(" ")
        );
    }
    let mut legs = 0;
    for &super::LandedStep { foot, landed, .. } in &rec.footsteps {
        legs = legs.max(foot + 1);
        let col = FOOT_COLOURS[foot % FOOT_COLOURS.len()];
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{col}" fill-opacity="0.55"/>"#,
            map.px(landed.x),
            map.pz(landed.z)
        );
    }
    for &super::LandedStep {
        foot,
        landed,
        predicted,
        ..
    } in &rec.footsteps
    {
        if !predicted.is_finite() {
            continue;
        }
        let col = FOOT_COLOURS[foot % FOOT_COLOURS.len()];
        let (px, pz) = (map.px(predicted.x), map.pz(predicted.z));
        let _ = writeln!(
            s,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{px:.1}" y2="{pz:.1}" stroke="{col}" stroke-width="1"/><path d="M{:.1},{:.1}l7,7m0,-7l-7,7" stroke="white" stroke-width="3.5"/><path d="M{:.1},{:.1}l7,7m0,-7l-7,7" stroke="{col}" stroke-width="1.6"/>"#,
            map.px(landed.x),
            map.pz(landed.z),
            px - 3.5,
            pz - 3.5,
            px - 3.5,
            pz - 3.5
        );
    }
    // Legend: path, landed, predicted, and a colour per leg.
    let y = map.legend_y();
    let _ = writeln!(
        s,
        r##"<line x1="10" y1="{:.1}" x2="34" y2="{:.1}" stroke="#9e9e9e" stroke-width="2" stroke-dasharray="6 4"/><text x="40" y="{y:.1}">path</text><circle cx="90" cy="{:.1}" r="3.5" fill="#555" fill-opacity="0.55"/><text x="98" y="{y:.1}">landed</text><path d="M150,{:.1}l7,7m0,-7l-7,7" stroke="#555" stroke-width="1.6"/><text x="162" y="{y:.1}">predicted at lift-off</text>"##,
        y - 4.0,
        y - 4.0,
        y - 4.0,
        y - 7.5
    );
    for (leg, colour) in FOOT_COLOURS.iter().enumerate().take(legs) {
        let x = 300.0 + 70.0 * leg as f32;
        let _ = writeln!(
            s,
            r#"<rect x="{x:.0}" y="{:.1}" width="10" height="10" fill="{}"/><text x="{:.0}" y="{y:.1}">leg {leg}</text>"#,
            y - 9.0,
            colour,
            x + 14.0
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A frame-time histogram: log time axis (so a slow frame does not squash the rest into one
/// bar), frame counts on the y axis, every non-empty bin at least 2 px tall, the median,
/// 99th percentile and slowest frame marked, and `budget` (milliseconds and what budget it
/// is) drawn and named as that.
pub fn frame_time_svg(
    path: &FsPath,
    times_ms: &[f64],
    budget: Option<(f64, &str)>,
    title: &str,
) -> Result<()> {
    std::fs::write(path, frame_time_text(times_ms, budget, title)).map_err(|e| Error::io(path, e))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

fn frame_time_text(times_ms: &[f64], budget: Option<(f64, &str)>, title: &str) -> String {
    let (w, h) = (820.0f64, 360.0f64);
    let (left, right, top, bottom) = (64.0, w - 20.0, 64.0, h - 58.0);
    let mut t: Vec<f64> = times_ms
        .iter()
        .copied()
        .filter(|t| t.is_finite() && *t > 0.0)
        .collect();
    t.sort_by(f64::total_cmp);
    let (p50, p99, max) = (
        percentile(&t, 0.5),
        percentile(&t, 0.99),
        percentile(&t, 1.0),
    );
    let mut lo = t.first().copied().unwrap_or(0.01) / 1.3;
    let mut hi = max.max(1e-3) * 1.3;
    if let Some((b, _)) = budget.filter(|b| b.0 > 0.0) {
        lo = lo.min(b / 1.3);
        hi = hi.max(b * 1.3);
    }
    let (l0, l1) = (lo.log10().floor(), hi.log10().ceil());
    let x = |ms: f64| left + (ms.log10() - l0) / (l1 - l0) * (right - left);
    let bins = 60usize;
    let mut count = vec![0usize; bins];
    for &v in &t {
        let b = ((v.log10() - l0) / (l1 - l0) * bins as f64).floor() as usize;
        count[b.min(bins - 1)] += 1;
    }
    let peak = count.iter().copied().max().unwrap_or(1).max(1) as f64;
    let ystep = nice_step(peak, 5.0).max(1.0);
    let ytop = (peak / ystep).ceil() * ystep;
    let y = |c: f64| bottom - c / ytop * (bottom - top);
    let over = |ms: f64| budget.is_some_and(|(b, _)| ms > b);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="8" y="19" font-size="13">{}</text><text x="8" y="37" fill="#555">{} frames: median {p50:.3} ms, 99th percentile {p99:.3} ms, slowest {max:.3} ms</text>"##,
        escape(title),
        t.len()
    );
    // Y axis: counts.
    let mut c = 0.0;
    while c <= ytop + 1e-9 {
        let py = y(c);
        let _ = writeln!(
            s,
            r##"<line x1="{left}" y1="{py:.1}" x2="{right}" y2="{py:.1}" stroke="#eeeeee"/><text x="{:.1}" y="{:.1}" text-anchor="end" fill="#555">{c:.0}</text>"##,
            left - 5.0,
            py + 4.0
        );
        c += ystep;
    }
    let _ = writeln!(
        s,
        r##"<text x="16" y="{:.1}" text-anchor="middle" fill="#555" transform="rotate(-90 16 {:.1})">frames</text>"##,
        (top + bottom) / 2.0,
        (top + bottom) / 2.0
    );
    // Bars, at least 2 px tall when not empty (a single slow frame shows).
    let bw = (right - left) / bins as f64;
    for (i, &n) in count.iter().enumerate() {
        if n == 0 {
            continue;
        }
        let bh = ((bottom - top) * n as f64 / ytop).max(2.0);
        let centre = 10f64.powf(l0 + (i as f64 + 0.5) / bins as f64 * (l1 - l0));
        let _ = writeln!(
            s,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{bh:.1}" fill="{}"><title>{n} frames</title></rect>"#,
            left + i as f64 * bw,
            bottom - bh,
            (bw - 1.0).max(1.0),
            if over(centre) { "#e57373" } else { "#64b5f6" }
        );
    }
    // X axis: decades, with 2 and 5 between.
    let _ = writeln!(
        s,
        r##"<line x1="{left}" y1="{bottom:.1}" x2="{right}" y2="{bottom:.1}" stroke="#333"/>"##
    );
    let mut d = l0;
    while d <= l1 + 1e-9 {
        for m in [1.0, 2.0, 5.0] {
            let ms = m * 10f64.powf(d);
            if ms > 10f64.powf(l1) * 1.0001 {
                break;
            }
            let px = x(ms);
            let label = if ms >= 1.0 {
                format!("{ms:.0}")
            } else {
                format!("{ms}")
            };
            let _ = writeln!(
                s,
                r##"<line x1="{px:.1}" y1="{bottom:.1}" x2="{px:.1}" y2="{:.1}" stroke="#333"/><text x="{px:.1}" y="{:.1}" text-anchor="middle" fill="#555">{label}</text>"##,
                bottom + if m == 1.0 { 6.0 } else { 3.0 },
                bottom + 18.0
            );
        }
        d += 1.0;
    }
    let _ = writeln!(
        s,
        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" fill="#555">frame time, ms (log scale)</text>"##,
        (left + right) / 2.0,
        bottom + 36.0
    );
    // Percentiles, labelled at the top, staggered so they do not overlap.
    for (k, (name, v, col)) in [
        ("median", p50, "#2e7d32"),
        ("p99", p99, "#6a1b9a"),
        ("slowest", max, "#424242"),
    ]
    .into_iter()
    .enumerate()
    {
        if t.is_empty() {
            break;
        }
        let px = x(v);
        let _ = writeln!(
            s,
            r##"<line x1="{px:.1}" y1="{top:.1}" x2="{px:.1}" y2="{bottom:.1}" stroke="{col}" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" fill="{col}">{name} {v:.3}</text>"##,
            px + 3.0,
            top + 12.0 + 13.0 * k as f64
        );
    }
    if let Some((b, what)) = budget.filter(|b| b.0 > 0.0) {
        let px = x(b);
        let n_over = t.iter().filter(|&&v| v > b).count();
        let _ = writeln!(
            s,
            r##"<line x1="{px:.1}" y1="{top:.1}" x2="{px:.1}" y2="{bottom:.1}" stroke="#c62828" stroke-width="2" stroke-dasharray="5 3"/><text x="{left}" y="{:.1}" fill="#c62828">dashed: {} {b:.2} ms; red bars: the {n_over} frames whose whole update took longer</text>"##,
            h - 6.0,
            escape(what)
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_are_one_two_or_five_times_a_power_of_ten() {
        assert_eq!(nice_step(10.0, 5.0), 2.0);
        assert_eq!(nice_step(0.9, 8.0), 0.1);
        assert_eq!(nice_step(37.0, 5.0), 5.0);
        assert_eq!(nice_step(700.0, 5.0), 100.0);
    }

    #[test]
    fn the_histogram_shows_a_lone_slow_frame_and_names_its_marks() {
        // 719 fast frames and one 100 times slower: on a linear axis they would share a bar.
        let mut t = vec![0.06; 719];
        t.push(6.0);
        let svg = frame_time_text(&t, Some((1.0, "search budget")), "demo");
        assert!(svg.contains("720 frames: median 0.060 ms"), "{svg}");
        assert!(svg.contains("slowest 6.000"));
        assert!(svg.contains("dashed: search budget 1.00 ms"));
        assert!(svg.contains("the 1 frames whose whole update took longer"));
        assert!(svg.contains("frame time, ms (log scale)") && svg.contains(">frames</text>"));
        // Two bars: the 719 and the one, which is still at least 2 px tall.
        let bars: Vec<&str> = svg.lines().filter(|l| l.starts_with("<rect x=")).collect();
        assert_eq!(bars.len(), 2, "{bars:?}");
        assert!(bars[1].contains("<title>1 frames</title>") && bars[1].contains("#e57373"));
        let height: f64 = bars[1]
            .split("height=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(height >= 2.0);
        // Decade ticks of a log axis.
        for label in [">0.01<", ">0.1<", ">1<", ">10<"] {
            assert!(svg.contains(label), "{label}");
        }
    }

    #[test]
    fn a_map_has_metre_ticks_and_a_scale_bar() {
        let map = Map::new([(0.0, 0.0), (10.0, 4.0)].into_iter(), 0.5, 900.0, false);
        let mut s = String::new();
        map.begin(&mut s, "a <b> & c");
        assert!(s.contains("a &lt;b&gt; &amp; c"));
        assert!(s.contains(">x, m<") && s.contains("z, m (up the page)"));
        assert!(s.contains(" m</text>"), "scale bar");
        // 1 m is `scale` pixels, to the right and up the page.
        assert!((map.px(1.0) - map.px(0.0) - map.scale).abs() < 1e-3);
        assert!(map.pz(1.0) < map.pz(0.0));
        let mirrored = Map::new([(0.0, 0.0), (10.0, 4.0)].into_iter(), 0.5, 900.0, true);
        assert!(mirrored.px(1.0) < mirrored.px(0.0));
    }
}
