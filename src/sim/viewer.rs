//! The viewer: one self-contained HTML file (no network) that plays recorded runs back side
//! by side — skeletons, footbase targets, predicted footsteps, paths and terrain — with
//! play/pause, scrub, speed and character selection.

use std::fmt::Write as _;
use std::path::Path as FsPath;

use crate::error::{Error, Result};
use crate::runtime::ground::Ground;

use super::Recording;

/// One run to show.
pub struct Run<'a> {
    /// Title (e.g. "retargeted").
    pub title: &'a str,
    /// The recording (with joints for skeletons).
    pub recording: &'a Recording,
}

fn push_num(out: &mut String, v: f32) {
    if v.is_finite() {
        let r = (v * 1000.0).round() / 1000.0;
        let _ = write!(out, "{r}");
    } else {
        out.push_str("null");
    }
}

fn run_json(out: &mut String, run: &Run, step: usize) {
    let rec = run.recording;
    let n = rec.names.len();
    let legs = rec.legs;
    let _ = write!(out, "{{\"title\":{:?},\"dt\":", run.title);
    push_num(out, rec.dt * step as f32);
    let _ = write!(out, ",\"legs\":{legs},\"names\":[");
    for (i, name) in rec.names.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{name:?}");
    }
    out.push_str("],\"parents\":[");
    for (i, p) in rec.parents.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{p:?}");
    }
    out.push_str("],\"paths\":[");
    for (i, p) in rec.paths.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push('[');
        for (k, v) in p.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            push_num(out, v.x);
            out.push(',');
            push_num(out, v.z);
        }
        out.push(']');
    }
    out.push_str("],\"frames\":[");
    let mut first = true;
    for f in (0..rec.frames).step_by(step.max(1)) {
        if !first {
            out.push(',');
        }
        first = false;
        out.push('[');
        for c in 0..n {
            if c > 0 {
                out.push(',');
            }
            let r = rec.root[f * n + c];
            out.push_str("{\"r\":[");
            for (k, v) in r.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                push_num(out, *v);
            }
            out.push_str("],\"f\":[");
            for k in 0..legs {
                let v = rec.feet[(f * n + c) * legs + k];
                let t = rec.targets[(f * n + c) * legs + k];
                if k > 0 {
                    out.push(',');
                }
                for (i, x) in [v[0], v[1], v[2], v[4], t[3], t[4], t[5]]
                    .iter()
                    .enumerate()
                {
                    if i > 0 {
                        out.push(',');
                    }
                    push_num(out, *x);
                }
            }
            out.push(']');
            if let Some((skel, joints)) = rec.joints.get(f * n + c) {
                let _ = write!(out, ",\"s\":{skel},\"j\":[");
                for (k, j) in joints.iter().enumerate() {
                    if k > 0 {
                        out.push(',');
                    }
                    push_num(out, j.x);
                    out.push(',');
                    push_num(out, j.y);
                    out.push(',');
                    push_num(out, j.z);
                }
                out.push(']');
            }
            out.push('}');
        }
        out.push(']');
    }
    out.push_str("]}");
}

/// Writes the viewer for `runs` (recorded frames are shown every `step`-th) over `ground`.
pub fn write_viewer(
    path: &FsPath,
    title: &str,
    runs: &[Run],
    ground: &dyn Ground,
    step: usize,
) -> Result<()> {
    let mut data = String::with_capacity(1 << 20);
    data.push_str("{\"runs\":[");
    for (i, r) in runs.iter().enumerate() {
        if i > 0 {
            data.push(',');
        }
        run_json(&mut data, r, step);
    }
    // Terrain heights over the area of the paths.
    let (mut lo, mut hi) = ((f32::MAX, f32::MAX), (f32::MIN, f32::MIN));
    for r in runs {
        for p in r.recording.paths.iter().flatten() {
            lo = (lo.0.min(p.x), lo.1.min(p.z));
            hi = (hi.0.max(p.x), hi.1.max(p.z));
        }
    }
    if lo.0 > hi.0 {
        lo = (-5.0, -5.0);
        hi = (5.0, 5.0);
    }
    let (x0, z0) = (lo.0 - 2.0, lo.1 - 2.0);
    let cell = 0.5f32;
    let nx = (((hi.0 + 2.0 - x0) / cell).ceil() as usize + 1).min(400);
    let nz = (((hi.1 + 2.0 - z0) / cell).ceil() as usize + 1).min(400);
    let _ = write!(
        data,
        "],\"terrain\":{{\"x0\":{x0},\"z0\":{z0},\"cell\":{cell},\"nx\":{nx},\"nz\":{nz},\"h\":["
    );
    for j in 0..nz {
        for i in 0..nx {
            if i + j > 0 {
                data.push(',');
            }
            let (x, z) = (x0 + i as f32 * cell, z0 + j as f32 * cell);
            let h = ground.raycast_down(x, z, 1000.0).map_or(0.0, |h| h.height);
            push_num(&mut data, h);
        }
    }
    data.push_str("]}}");
    let html = TEMPLATE
        .replace("__TITLE__", &title.replace('<', "&lt;"))
        .replace("__DATA__", &data);
    std::fs::write(path, html).map_err(|e| Error::io(path, e))
}

const TEMPLATE: &str = r##"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>footfall — __TITLE__</title>
<style>
body{margin:0;font:14px system-ui,sans-serif;background:#15171c;color:#ddd}
header{padding:8px 12px;display:flex;gap:12px;align-items:center;flex-wrap:wrap}
header h1{font-size:16px;margin:0 12px 0 0}
#views{display:flex;gap:6px;padding:0 6px}
.view{flex:1;position:relative}
.view canvas{width:100%;height:70vh;background:#1d2027;border-radius:4px;display:block}
.view .label{position:absolute;left:10px;top:8px;font-weight:600}
#status{padding:4px 12px;color:#9a9}
input[type=range]{width:320px}
.legend span{margin-right:12px}
</style></head><body>
<header><h1>footfall — __TITLE__</h1>
<button id="play">Pause</button>
<input id="scrub" type="range" min="0" max="0" value="0">
<span id="time">0.00 s</span>
<label>speed <select id="speed"><option>0.25</option><option>0.5</option><option selected>1</option><option>2</option></select></label>
<label>character <select id="who"><option value="-1">all</option></select></label>
<label>view <select id="cam"><option value="orbit">orbit</option><option value="top">top</option></select></label>
<span class="legend"><span style="color:#e8e8e8">skeleton</span><span style="color:#4fc3f7">footbase (after IK)</span><span style="color:#ffb74d">predicted footstep</span><span style="color:#81c784">path</span></span>
</header>
<div id="views"></div>
<div id="status"></div>
<script>
"use strict";
window.__viewerErrors = [];
window.addEventListener("error", e => { window.__viewerErrors.push(String(e.message)); document.getElementById("status").textContent = "error: " + e.message; });
const DATA = __DATA__;
window.__framesDrawn = 0;
const runs = DATA.runs, T = DATA.terrain;
const nFrames = Math.min(...runs.map(r => r.frames.length));
const dt = runs[0].dt;
const scrub = document.getElementById("scrub"), playBtn = document.getElementById("play");
const who = document.getElementById("who"), speedSel = document.getElementById("speed"), camSel = document.getElementById("cam");
scrub.max = String(Math.max(0, nFrames - 1));
runs[0].names.forEach((n, i) => { const o = document.createElement("option"); o.value = String(i); o.textContent = n; who.appendChild(o); });
const views = runs.map(r => {
  const div = document.createElement("div"); div.className = "view";
  const c = document.createElement("canvas"); const l = document.createElement("div"); l.className = "label"; l.textContent = r.title;
  div.appendChild(c); div.appendChild(l); document.getElementById("views").appendChild(div);
  return { run: r, canvas: c, ctx: c.getContext("2d") };
});
let playing = true, t = 0, yaw = 0.6, pitch = 0.55, dist = 14, last = performance.now();
playBtn.onclick = () => { playing = !playing; playBtn.textContent = playing ? "Pause" : "Play"; };
scrub.oninput = () => { t = Number(scrub.value); draw(); };
let drag = null;
document.getElementById("views").addEventListener("mousedown", e => drag = [e.clientX, e.clientY]);
window.addEventListener("mouseup", () => drag = null);
window.addEventListener("mousemove", e => { if (!drag) return; yaw += (e.clientX - drag[0]) * 0.01; pitch = Math.min(1.5, Math.max(0.05, pitch + (e.clientY - drag[1]) * 0.01)); drag = [e.clientX, e.clientY]; draw(); });
document.getElementById("views").addEventListener("wheel", e => { dist = Math.min(80, Math.max(2, dist * (e.deltaY > 0 ? 1.1 : 0.9))); e.preventDefault(); draw(); }, { passive: false });
function center(frame) {
  const i = Number(who.value);
  const chars = runs[0].frames[frame];
  if (i >= 0) return [chars[i].r[0], chars[i].r[1] + 0.9, chars[i].r[2]];
  let x = 0, y = 0, z = 0; chars.forEach(c => { x += c.r[0]; y += c.r[1]; z += c.r[2]; });
  const n = Math.max(1, chars.length); return [x / n, y / n + 0.9, z / n];
}
function camera(v, frame) {
  const w = v.canvas.clientWidth, h = v.canvas.clientHeight;
  if (v.canvas.width !== w || v.canvas.height !== h) { v.canvas.width = w; v.canvas.height = h; }
  const c = center(frame), top = camSel.value === "top";
  const p = top ? 1.5 : pitch, d = Number(who.value) >= 0 ? Math.min(dist, 6) : dist;
  const eye = [c[0] + d * Math.cos(p) * Math.sin(yaw), c[1] + d * Math.sin(p), c[2] + d * Math.cos(p) * Math.cos(yaw)];
  const f = norm([c[0] - eye[0], c[1] - eye[1], c[2] - eye[2]]);
  const r = norm(cross(f, [0, 1, 0])), u = cross(r, f);
  const focal = h * 1.2;
  return pt => {
    const q = [pt[0] - eye[0], pt[1] - eye[1], pt[2] - eye[2]];
    const z = dot(q, f); if (z < 0.1) return null;
    return [w / 2 + focal * dot(q, r) / z, h / 2 - focal * dot(q, u) / z];
  };
}
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
function line(ctx, P, a, b) { const p = P(a), q = P(b); if (!p || !q) return; ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke(); }
function ground(x, z) {
  const gx = Math.min(T.nx - 1, Math.max(0, (x - T.x0) / T.cell)), gz = Math.min(T.nz - 1, Math.max(0, (z - T.z0) / T.cell));
  return T.h[Math.round(gz) * T.nx + Math.round(gx)];
}
function drawView(v, frame) {
  const ctx = v.ctx, P = camera(v, frame), run = v.run;
  ctx.clearRect(0, 0, v.canvas.width, v.canvas.height);
  ctx.strokeStyle = "#2f3440"; ctx.lineWidth = 1;
  for (let j = 0; j < T.nz; j += 2) for (let i = 0; i + 2 < T.nx; i += 2) {
    const x = T.x0 + i * T.cell, z = T.z0 + j * T.cell;
    line(ctx, P, [x, T.h[j * T.nx + i], z], [x + 2 * T.cell, T.h[j * T.nx + i + 2], z]);
  }
  for (let i = 0; i < T.nx; i += 2) for (let j = 0; j + 2 < T.nz; j += 2) {
    const x = T.x0 + i * T.cell, z = T.z0 + j * T.cell;
    line(ctx, P, [x, T.h[j * T.nx + i], z], [x, T.h[(j + 2) * T.nx + i], z + 2 * T.cell]);
  }
  const sel = Number(who.value);
  run.paths.forEach((p, c) => {
    ctx.strokeStyle = sel < 0 || sel === c ? "#81c784" : "#3d5c3e"; ctx.lineWidth = 2;
    for (let k = 2; k + 1 < p.length; k += 2) line(ctx, P, [p[k - 2], ground(p[k - 2], p[k - 1]) + 0.01, p[k - 1]], [p[k], ground(p[k], p[k + 1]) + 0.01, p[k + 1]]);
  });
  const chars = run.frames[frame];
  chars.forEach((ch, c) => {
    const dim = sel >= 0 && sel !== c;
    if (ch.j) {
      const par = run.parents[ch.s];
      ctx.strokeStyle = dim ? "#666" : "#e8e8e8"; ctx.lineWidth = dim ? 1.5 : 2.5;
      for (let k = 0; k < par.length; k++) if (par[k] >= 0) line(ctx, P, [ch.j[3 * k], ch.j[3 * k + 1], ch.j[3 * k + 2]], [ch.j[3 * par[k]], ch.j[3 * par[k] + 1], ch.j[3 * par[k] + 2]]);
    }
    for (let k = 0; k < run.legs; k++) {
      const f = ch.f.slice(7 * k, 7 * k + 7);
      const p = P([f[0], f[1], f[2]]);
      if (p) { ctx.fillStyle = f[3] > 0.5 ? "#4fc3f7" : "#2a6d8a"; ctx.beginPath(); ctx.arc(p[0], p[1], dim ? 2.5 : 4, 0, 7); ctx.fill(); }
      const q = P([f[4], f[5], f[6]]);
      if (q && f[3] < 0.5) { ctx.strokeStyle = "#ffb74d"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(q[0] - 5, q[1] - 5); ctx.lineTo(q[0] + 5, q[1] + 5); ctx.moveTo(q[0] + 5, q[1] - 5); ctx.lineTo(q[0] - 5, q[1] + 5); ctx.stroke(); }
    }
  });
}
function draw() {
  const frame = Math.min(nFrames - 1, Math.max(0, Math.floor(t)));
  views.forEach(v => drawView(v, frame));
  scrub.value = String(frame);
  document.getElementById("time").textContent = (frame * dt).toFixed(2) + " s";
  window.__framesDrawn++;
}
function tick(now) {
  const el = (now - last) / 1000; last = now;
  if (playing && nFrames > 1) { t += el / dt * Number(speedSel.value); if (t >= nFrames) t = 0; }
  draw(); requestAnimationFrame(tick);
}
// Self-check (read by the browser test): draw two frames, compare pixels.
function checksum(v) { const d = v.ctx.getImageData(0, 0, v.canvas.width, v.canvas.height).data; let h = 0; for (let i = 0; i < d.length; i += 7) h = (h * 31 + d[i]) >>> 0; return h; }
(function selfCheck() {
  t = 0; draw(); const a = checksum(views[0]);
  t = Math.floor(nFrames / 2); draw(); const b = checksum(views[0]);
  // Exercise the controls once: a character, the top view, the last frame, then back.
  who.value = "0"; camSel.value = "top"; t = nFrames - 1; draw();
  who.value = "-1"; camSel.value = "orbit"; speedSel.value = "2";
  t = 0;
  document.body.dataset.pixelsChanged = String(a !== b);
  document.body.dataset.frames = String(nFrames);
  setTimeout(() => { document.body.dataset.errors = String(window.__viewerErrors.length); document.body.dataset.framesDrawn = String(window.__framesDrawn); }, 500);
})();
document.getElementById("status").textContent = runs.length + " runs, " + runs[0].names.length + " characters, " + nFrames + " frames. Drag to orbit, wheel to zoom.";
requestAnimationFrame(tick);
</script></body></html>
"##;
