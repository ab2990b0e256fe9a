//! The viewer: one self-contained HTML file (no network; canvas 2D, and three.js inlined
//! for a glTF character's skinned mesh, [`Mesh`]) that plays recorded runs back side by
//! side — skeletons or skinned meshes, footbase targets, predicted footsteps, paths and
//! terrain — and debugs the motion matching: play/pause, scrub, frame steps (buttons, ←
//! and →), speed, character selection (the camera fits every character, or follows the one
//! selected), orbit/top view and zoom; per character a panel (the clip and clip frame
//! playing, the planted feet, the last search and the next, the run's figures); feet
//! coloured when they float, slide or penetrate ([`FLOAT_HEIGHT`], [`SLIDE_DISTANCE`],
//! [`PENETRATION_DEPTH`]); and, for a run recorded with searches ([`Recording::searches`]),
//! the desired trajectory against the chosen frame's from each search to the next, and the
//! list of the character's searches, each opening its cost by feature group, the cost of
//! continuing, the filter and the runners-up.
//!
//! The page reads its URL's fragment: `#frame=N` pauses at simulation frame `N` (the
//! nearest shown one), `char=NAME` (or an index) selects a character, `focus=NAME` shows
//! one in the panel without the camera following it, `search=N` opens the character's
//! search at simulation frame `N`, or the nearest (pausing there), `run=K` picks the run whose searches
//! are listed, `cam=top`, `speed=2`, `draw=mesh|both|skeleton`, `zoom=2` (twice as far). It writes what it shows into
//! `<body>`'s data attributes (`data-frame`, `data-focus`, `data-clip`, `data-speed`,
//! `data-canvas`: a checksum of the canvases while paused, `data-roots-in-view`,
//! `data-errors`; with a mesh `data-mesh` = `ready` once loaded and, paused, `data-mesh-cover`
//! and `data-mesh-beside`: how many of the focused character's joints, and of four points a
//! metre to its sides, its mesh covers within 2 pixels), for tests.

use std::fmt::Write as _;
use std::path::Path as FsPath;

use glam::Vec3;

use crate::anim::rotation::yaw_quat;
use serde_json::{Value, json};

use crate::db::schema::SkeletonInfo;
use crate::error::{Error, Result};
use crate::runtime::ground::Ground;

use super::export::SkinnedSource;

use super::posed::{height, planted_slide};
use super::{CONTACT_TOLERANCE, Recording, Summary};

/// A planted foot whose lowest sole point is more than this above the ground under it
/// floats (drawn in the "float" colour), metres.
pub const FLOAT_HEIGHT: f32 = CONTACT_TOLERANCE;
/// A foot planted in this frame and the one before whose sole moved more than this
/// horizontally between them slides (the "slide" colour), metres: the sole point on the
/// ground at both frames that moved least, else the lower one, as the planted slide is
/// metered.
pub const SLIDE_DISTANCE: f32 = 0.002;
/// A foot with a sole point more than this below the ground under it penetrates (the
/// "penetration" colour), metres.
pub const PENETRATION_DEPTH: f32 = CONTACT_TOLERANCE;

/// Foot flags in the viewer's data: floating, sliding, penetrating.
const FLOATS: u8 = 1;
const SLIDES: u8 = 2;
const PENETRATES: u8 = 4;

/// One run to show.
pub struct Run<'a> {
    /// Title (e.g. "retargeted").
    pub title: &'a str,
    /// The recording (with joints for skeletons, and searches for the search debugger).
    pub recording: &'a Recording,
    /// Its figures ([`super::measure`] of `recording`), shown per character in the panel
    /// (`None`: none shown).
    pub summary: Option<&'a Summary>,
}

/// A glTF character to draw the runs' characters with, skinned: its source file and the
/// database's skeletons (the recordings must keep their poses, [`super::Output::export`]).
/// The viewer then inlines three.js ([`THREE_BUNDLE`]) and the file.
pub struct Mesh<'a> {
    /// The character's `.glb` (the one the database's clips came from).
    pub source: &'a SkinnedSource,
    /// The database's skeletons.
    pub skeletons: &'a [SkeletonInfo],
}

/// The parts of three.js (MIT licence) the viewer inlines to draw skinned characters, one
/// minified script defining `FFThree`; `three/build.sh` makes it from pinned versions.
pub const THREE_BUNDLE: &str = include_str!("three/three-bundle.js");

/// Bytes per joint per frame of a skinned pose: the node rotation as four `i16` (× 32767),
/// its translation as three `f32`, little-endian.
const POSE_BYTES: usize = 20;

/// Character `c`'s poses on the mesh's joint nodes, every `step`-th frame: `{"nodes":[..],
/// "data":"base64"}` ([`POSE_BYTES`] per joint per frame).
fn skin_json(out: &mut String, rec: &Recording, mesh: &Mesh, c: usize, step: usize) -> Result<()> {
    use base64::Engine as _;
    let clip = super::export::character_clip(rec, mesh.skeletons, c)?;
    let poses = mesh.source.node_poses(&clip)?;
    let joints = poses.nodes.len();
    let mut bytes = Vec::with_capacity(poses.frames.div_ceil(step) * joints * POSE_BYTES);
    for f in (0..poses.frames).step_by(step) {
        for j in 0..joints {
            for v in poses.rotation(j, f).to_array() {
                bytes.extend_from_slice(
                    &((v.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes(),
                );
            }
            for v in poses.translation(j, f).to_array() {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let _ = write!(
        out,
        "{{\"nodes\":{},\"data\":\"{}\"}}",
        json!(poses.nodes),
        base64::engine::general_purpose::STANDARD.encode(&bytes)
    );
    Ok(())
}

fn push_num(out: &mut String, v: f32) {
    if v.is_finite() {
        let r = (v * 1000.0).round() / 1000.0;
        let _ = write!(out, "{r}");
    } else {
        out.push_str("null");
    }
}

fn push_str(out: &mut String, s: &str) {
    out.push_str(&serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into()));
}

/// `v` rounded to millimetres (`null` when not finite).
fn mm(v: f32) -> Value {
    if v.is_finite() {
        json!(((v as f64) * 1000.0).round() / 1000.0)
    } else {
        Value::Null
    }
}

/// `v` to five significant digits (`null` when not finite).
fn sig(v: f64) -> Value {
    if v.is_finite() {
        json!(format!("{v:.4e}").parse::<f64>().unwrap_or(v))
    } else {
        Value::Null
    }
}

/// What is wrong with a foot at frame `f` of character `c`: its flags ([`FLOATS`],
/// [`SLIDES`], [`PENETRATES`]), its lowest sole point's height above the ground and its
/// slide since the previous frame (NaN unless planted at both), metres.
fn foot_state(
    rec: &Recording,
    ground: &dyn Ground,
    f: usize,
    c: usize,
    k: usize,
) -> (u8, f32, f32) {
    let (n, legs) = (rec.names.len(), rec.legs);
    let at = |f: usize| (f * n + c) * legs + k;
    let (Some(&[heel, toe]), Some(foot)) = (rec.soles.get(at(f)), rec.feet.get(at(f))) else {
        return (0, f32::NAN, f32::NAN);
    };
    let planted = foot[4] > 0.5;
    let (hh, ht) = (height(ground, heel), height(ground, toe));
    let lowest = hh.min(ht);
    let mut flags = 0;
    if planted && lowest > FLOAT_HEIGHT {
        flags |= FLOATS;
    }
    if lowest < -PENETRATION_DEPTH {
        flags |= PENETRATES;
    }
    let mut slide = f32::NAN;
    if planted
        && f > 0
        && let (Some(&[ph, pt]), Some(before)) = (rec.soles.get(at(f - 1)), rec.feet.get(at(f - 1)))
        && before[4] > 0.5
    {
        let d = planted_slide(ground, [heel, toe], [hh, ht], [ph, pt]);
        slide = d;
        if d > SLIDE_DISTANCE {
            flags |= SLIDES;
        }
    }
    (flags, lowest, slide)
}

/// The run's searches, with their trajectories in the world (by the root at the search's
/// frame), and the feature groups' names their costs are listed by.
fn searches_json(rec: &Recording) -> (Value, Value) {
    let n = rec.names.len();
    // Every record lists the schema's feature groups, in the schema's order.
    let groups: Vec<&str> = rec.searches.first().map_or_else(Vec::new, |(_, _, r)| {
        r.groups.iter().map(|g| g.group.as_str()).collect()
    });
    let mut out = Vec::with_capacity(rec.searches.len());
    for (frame, c, r) in &rec.searches {
        let Some(root) = rec.root.get(frame * n + c) else {
            continue;
        };
        let turn = yaw_quat(root[3]);
        let world = |p: &[f32; 2]| {
            let w = turn * Vec3::new(p[0], 0.0, p[1]);
            json!([mm(root[0] + w.x), mm(root[2] + w.z)])
        };
        let costs: Vec<Value> = r
            .groups
            .iter()
            .map(|g| json!([sig(g.chosen as f64), sig(g.playing as f64)]))
            .collect();
        let outcome = serde_json::to_value(r.outcome).unwrap_or(Value::Null);
        out.push(json!({
            "f": frame,
            "c": c,
            "o": outcome,
            "p": r.playing,
            "x": r.chosen,
            "cost": if r.chosen.is_some() { sig(r.cost as f64) } else { Value::Null },
            "cc": sig(r.continue_cost as f64),
            "e": r.exact,
            "fo": r.forced,
            "w": r.waited,
            "rl": r.relaxed,
            "g": costs,
            "k": r.candidates.iter().map(|&(f, c)| json!([f, sig(c as f64)])).collect::<Vec<_>>(),
            "fi": r.filter,
            "o0": [mm(root[0]), mm(root[2])],
            "d": r.desired.iter().map(world).collect::<Vec<_>>(),
            "m": r.matched.iter().map(world).collect::<Vec<_>>(),
        }));
    }
    (Value::Array(out), json!(groups))
}

/// Per character, the figures of the run the panel shows: rows of label and unit, and per
/// row the values by character.
fn metrics_json(summary: Option<&Summary>) -> Value {
    let Some(s) = summary else {
        return Value::Null;
    };
    type Row = (
        &'static str,
        &'static str,
        fn(&super::CharacterMetrics) -> Option<f64>,
    );
    let rows: [Row; 18] = [
        ("contact p99", "mm", |m| Some(m.posed.contact_p99_m * 1e3)),
        ("contact over 1 cm", "% planted foot-frames", |m| {
            Some(m.posed.contact_over_1cm * 100.0)
        }),
        ("planted slide mean", "mm/frame", |m| {
            Some(m.posed.slide_mean_mm)
        }),
        ("planted slide p99", "mm/frame", |m| {
            Some(m.posed.slide_p99_mm)
        }),
        ("penetration", "% foot-frames", |m| {
            Some(m.posed.penetration * 100.0)
        }),
        ("pops", "per second", |m| Some(m.posed.pops_per_second)),
        ("largest joint jump", "mm", |m| {
            Some(m.posed.jump_max_m * 1e3)
        }),
        ("bone length error max", "mm", |m| {
            Some(m.posed.bone_error_max_m * 1e3)
        }),
        ("transitions", "per second", |m| {
            Some(m.transitions_per_second)
        }),
        ("corrective steps", "count", |m| {
            Some(m.corrective_steps as f64)
        }),
        ("landing reach p95", "mm", |m| {
            Some(m.landing_reach_p95_m * 1e3)
        }),
        ("prediction p95", "mm", |m| Some(m.prediction_p95_m * 1e3)),
        ("prediction mean", "mm", |m| Some(m.prediction_mean_m * 1e3)),
        ("weighted skate", "mm/frame", |m| {
            Some(m.skate_weighted_mm_per_frame)
        }),
        ("path deviation RMS", "mm", |m| Some(m.path_rms_m * 1e3)),
        ("trajectory error", "mm", |m| {
            Some(m.trajectory_error_m * 1e3)
        }),
        ("stop error (root)", "mm", |m| {
            m.stop_root_m.map(|v| v * 1e3)
        }),
        ("searches that chose a frame", "count", |m| {
            Some(m.searches as f64)
        }),
    ];
    json!({
        "rows": rows.iter().map(|r| json!([r.0, r.1])).collect::<Vec<_>>(),
        "values": rows
            .iter()
            .map(|r| s.characters.iter().map(|m| r.2(m).map_or(Value::Null, sig)).collect::<Vec<_>>())
            .collect::<Vec<_>>(),
    })
}

fn run_json(
    out: &mut String,
    run: &Run,
    ground: &dyn Ground,
    mesh: Option<&Mesh>,
    step: usize,
) -> Result<()> {
    let rec = run.recording;
    let n = rec.names.len();
    let legs = rec.legs;
    out.push_str("{\"title\":");
    push_str(out, run.title);
    out.push_str(",\"dt\":");
    push_num(out, rec.dt * step as f32);
    let _ = write!(out, ",\"legs\":{legs},\"names\":[");
    for (i, name) in rec.names.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        push_str(out, name);
    }
    out.push_str("],\"legNames\":[");
    for k in 0..legs {
        if k > 0 {
            out.push(',');
        }
        push_str(
            out,
            &rec.leg_names
                .get(k)
                .cloned()
                .unwrap_or_else(|| format!("foot {k}")),
        );
    }
    out.push_str("],\"clips\":[");
    for (i, (name, first)) in rec.clips.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push('[');
        push_str(out, name);
        let _ = write!(out, ",{first}]");
    }
    out.push_str("],\"transitions\":");
    out.push_str(&json!(rec.transition_frames).to_string());
    let (searches, groups) = searches_json(rec);
    let _ = write!(
        out,
        ",\"recorded\":{},\"groups\":{groups},\"searches\":{searches},\"metrics\":{}",
        !rec.searches.is_empty(),
        metrics_json(run.summary)
    );
    out.push_str(",\"parents\":[");
    for (i, p) in rec.parents.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{p:?}");
    }
    out.push(']');
    if let Some(mesh) = mesh {
        out.push_str(",\"skin\":[");
        for c in 0..n {
            if c > 0 {
                out.push(',');
            }
            skin_json(out, rec, mesh, c, step)?;
        }
        out.push(']');
    }
    out.push_str(",\"paths\":[");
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
    let frames = rec.frames.min(rec.root.len() / n.max(1));
    for f in (0..frames).step_by(step.max(1)) {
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
            out.push(']');
            if let Some(p) = rec.played.get(f * n + c) {
                let _ = write!(out, ",\"p\":{p}");
            }
            out.push_str(",\"f\":[");
            for k in 0..legs {
                let at = (f * n + c) * legs + k;
                let v = rec.feet.get(at).copied().unwrap_or([f32::NAN; 6]);
                let t = rec.targets.get(at).copied().unwrap_or([f32::NAN; 6]);
                let (flags, lowest, slide) = foot_state(rec, ground, f, c, k);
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
                let _ = write!(out, ",{flags},");
                push_num(out, lowest);
                out.push(',');
                // Slides to a tenth of a millimetre.
                if slide.is_finite() {
                    let _ = write!(out, "{}", (slide * 1e4).round() / 1e4);
                } else {
                    out.push_str("null");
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
    Ok(())
}

/// Writes the viewer for `runs` (recorded frames are shown every `step`-th) over `ground`,
/// the characters drawn skinned with `mesh` when given (else as skeletons).
pub fn write_viewer(
    path: &FsPath,
    title: &str,
    runs: &[Run],
    ground: &dyn Ground,
    mesh: Option<&Mesh>,
    step: usize,
) -> Result<()> {
    if runs.is_empty() {
        return Err(Error::InvalidArgument(
            "the viewer needs a run to show".into(),
        ));
    }
    let step = step.max(1);
    let mut data = String::with_capacity(1 << 20);
    let _ = write!(data, "{{\"step\":{step},\"runs\":[");
    for (i, r) in runs.iter().enumerate() {
        if i > 0 {
            data.push(',');
        }
        run_json(&mut data, r, ground, mesh, step)?;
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
    let nx = (((hi.0 + 2.0 - x0) / cell).ceil() as usize + 1).clamp(2, 400);
    let nz = (((hi.1 + 2.0 - z0) / cell).ceil() as usize + 1).clamp(2, 400);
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
    data.push_str("]}");
    if let Some(mesh) = mesh {
        use base64::Engine as _;
        let _ = write!(
            data,
            ",\"mesh\":{{\"scale\":{},\"glb\":\"{}\"}}",
            mesh.source.scale_to_metres(),
            base64::engine::general_purpose::STANDARD.encode(mesh.source.bytes())
        );
    }
    data.push('}');
    // No "</script>" (or any "</") inside the script: "<\/" reads the same in JSON strings.
    let data = data.replace("</", "<\\/");
    // Pieces put together, not replaced: three.js's own text holds such tokens.
    let (head, rest) = TEMPLATE
        .split_once("__MESH_LIBRARY__")
        .expect("the template has a place for the mesh library");
    let (middle, tail) = rest
        .split_once("__DATA__")
        .expect("the template has a place for the data");
    let title = title.replace('&', "&amp;").replace('<', "&lt;");
    let mut html = String::with_capacity(data.len() + TEMPLATE.len() + THREE_BUNDLE.len());
    html.push_str(&head.replace("__TITLE__", &title));
    if mesh.is_some() {
        html.push_str("<script>");
        html.push_str(THREE_BUNDLE);
        html.push_str("</script>\n");
    }
    html.push_str(middle);
    html.push_str(&data);
    html.push_str(tail);
    std::fs::write(path, html).map_err(|e| Error::io(path, e))
}

const TEMPLATE: &str = r##"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>footfall — __TITLE__</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
*{box-sizing:border-box}
html,body{height:100%}
body{margin:0;font:13px system-ui,sans-serif;background:#15171c;color:#ddd;display:flex;flex-direction:column;overflow:hidden}
header{padding:6px 10px;display:flex;gap:8px 12px;align-items:center;flex-wrap:wrap;flex:none}
header h1{font-size:15px;margin:0 6px 0 0}
button,select{background:#2a2f3a;color:#ddd;border:1px solid #3a4150;border-radius:3px;font:inherit}
button{padding:1px 8px;cursor:pointer}
#scrub{width:240px}
#time{font-variant-numeric:tabular-nums;min-width:130px}
.legend{display:flex;flex-wrap:wrap;gap:2px 10px;font-size:12px}
.legend span{white-space:nowrap}
.legend i{display:inline-block;width:10px;height:10px;border-radius:50%;margin-right:4px;vertical-align:-1px}
#main{flex:1;min-height:0;display:flex;gap:6px;padding:0 6px}
#views{flex:1;min-width:0;display:flex;gap:6px}
.view{flex:1;min-width:0;position:relative}
.view canvas{position:absolute;left:0;top:0;width:100%;height:100%;background:#1d2027;border-radius:4px;display:block;cursor:grab}
.view canvas.over{background:transparent}
.view .label{position:absolute;left:10px;top:8px;font-weight:600;pointer-events:none}
aside{width:400px;flex:none;overflow-y:auto;background:#1a1d23;border-radius:4px;padding:2px 8px 8px;font-size:12px}
aside h2{font-size:13px;margin:6px 0 3px;color:#9cf}
aside h3{font-size:12px;margin:8px 0 2px;color:#aaa;font-weight:600}
table{border-collapse:collapse;width:100%}
td,th{padding:1px 4px;text-align:left;vertical-align:top}
th{color:#999;font-weight:normal}
.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
#list{max-height:22vh;overflow-y:auto;border:1px solid #2a2f3a;border-radius:3px;position:relative;font-size:12px}
#list th{position:sticky;top:0;background:#1a1d23}
#list tr.s{cursor:pointer}
#list tr.s:hover{background:#2a2f3a}
#list tr.cur{background:#23364a}
#list tr.open td{background:#33414f}
.bars{width:90px}
.bar{height:5px;margin:1px 0;border-radius:2px}
.muted{color:#888}
.o-transition{color:#ffb74d}.o-first{color:#81c784}.o-no_match,.o-invalid_query{color:#ff5252}.o-deferred{color:#888}
.fault-float{color:#ffea00}.fault-slide{color:#ff40ff}.fault-pen{color:#ff5c7a}
#status{padding:3px 10px;color:#9a9;flex:none;font-size:12px}
</style></head><body>
<header><h1>footfall — __TITLE__</h1>
<button id="play" title="play or pause (space)">Pause</button>
<button id="back" title="one frame back (←)">◀ frame</button>
<button id="fwd" title="one frame forward (→)">frame ▶</button>
<input id="scrub" type="range" min="0" max="0" value="0">
<span id="time">0.00 s</span>
<label>speed <select id="speed"><option>0.25</option><option>0.5</option><option selected>1</option><option>2</option></select></label>
<label>character <select id="who"><option value="-1">all</option></select></label>
<label>view <select id="cam"><option value="orbit">orbit</option><option value="top">top</option></select></label>
<label id="drawLabel" hidden>draw <select id="drawSel"><option value="mesh">mesh</option><option value="both">mesh + skeleton</option><option value="skeleton">skeleton</option></select></label>
<div class="legend">
<span style="color:#e8e8e8">— skeleton</span>
<span><i style="background:#4fc3f7"></i>footbase planted</span>
<span><i style="background:#2a6d8a"></i>in the air</span>
<span title="planted, its lowest sole point more than 1 cm above the ground"><i style="background:#ffea00"></i>float (planted, sole &gt; 1 cm up)</span>
<span title="planted, its sole moved more than 2 mm horizontally since the frame before"><i style="background:#ff40ff"></i>slide (planted, &gt; 2 mm in a frame)</span>
<span title="a sole point more than 1 cm below the ground"><i style="background:#ff1744"></i>penetration (sole &gt; 1 cm down)</span>
<span style="color:#ffb74d">✕ predicted footstep</span>
<span style="color:#81c784">— path</span>
<span style="color:#ffffff">- - desired trajectory</span>
<span style="color:#1de9b6">— chosen frame's trajectory</span>
</div>
</header>
<div id="main"><div id="views"></div>
<aside>
<section id="panel"></section>
<section id="searches"><h2 id="searches-title">searches</h2><div id="search-run"></div><div id="list"></div></section>
<section id="detail"></section>
<section id="metrics"></section>
</aside></div>
<div id="status"></div>
__MESH_LIBRARY__<script>
"use strict";
window.__viewerErrors = [];
window.addEventListener("error", e => { window.__viewerErrors.push(String(e.message)); document.getElementById("status").textContent = "error: " + e.message; document.body.dataset.errors = String(window.__viewerErrors.length); });
const DATA = __DATA__;
window.__framesDrawn = 0;
const runs = DATA.runs, T = DATA.terrain, STEP = DATA.step || 1;
const nFrames = Math.min(...runs.map(r => r.frames.length));
const dt = runs[0].dt, simDt = dt / STEP;
const $ = id => document.getElementById(id);
const scrub = $("scrub"), playBtn = $("play");
const who = $("who"), speedSel = $("speed"), camSel = $("cam"), drawSel = $("drawSel");
const FLOATS = 1, SLIDES = 2, PENETRATES = 4;
const COL = { planted: "#4fc3f7", air: "#2a6d8a", float: "#ffea00", slide: "#ff40ff", pen: "#ff1744", desired: "#ffffff", matched: "#1de9b6" };
scrub.max = String(Math.max(0, nFrames - 1));
const nChars = runs[0].names.length;
runs[0].names.forEach((n, i) => { const o = document.createElement("option"); o.value = String(i); o.textContent = n; who.appendChild(o); });
function esc(s) { return String(s).replace(/[&<>"]/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]); }
function clamp(v, a, b) { return Math.min(b, Math.max(a, v)); }
function fmt(v, d) { return v === null || v === undefined || !isFinite(v) ? "—" : Number(v).toFixed(d); }
function fmtCost(v) { if (v === null || v === undefined) return "∞"; const a = Math.abs(v); return a !== 0 && (a < 0.001 || a >= 1e5) ? v.toExponential(2) : v.toFixed(a < 1 ? 4 : 3); }
function plural(k, one, many) { return k + " " + (k === 1 ? one : many); }
function ground(x, z) {
  if (T.nx < 2 || T.nz < 2) return T.h[0] || 0;
  const gx = clamp((x - T.x0) / T.cell, 0, T.nx - 1), gz = clamp((z - T.z0) / T.cell, 0, T.nz - 1);
  const i = Math.min(T.nx - 2, Math.floor(gx)), j = Math.min(T.nz - 2, Math.floor(gz)), u = gx - i, v = gz - j;
  const h = (a, b) => T.h[b * T.nx + a];
  return (h(i, j) * (1 - u) + h(i + 1, j) * u) * (1 - v) + (h(i, j + 1) * (1 - u) + h(i + 1, j + 1) * u) * v;
}
// Per run: the paths on the ground (long segments split so they follow it), the searches by character.
runs.forEach(run => {
  run.ground = run.paths.map(p => {
    const out = [];
    for (let k = 0; k + 1 < p.length; k += 2) {
      if (k >= 2) {
        const [ax, az, bx, bz] = [p[k - 2], p[k - 1], p[k], p[k + 1]];
        const pieces = Math.max(1, Math.ceil(Math.hypot(bx - ax, bz - az) / 0.2));
        for (let s = 1; s < pieces; s++) { const x = ax + (bx - ax) * s / pieces, z = az + (bz - az) * s / pieces; out.push([x, ground(x, z) + 0.015, z]); }
      }
      out.push([p[k], ground(p[k], p[k + 1]) + 0.015, p[k + 1]]);
    }
    return out;
  });
  run.byChar = run.names.map(() => []);
  run.searches.forEach((s, i) => { if (run.byChar[s.c]) run.byChar[s.c].push(i); });
});
const searchRuns = runs.map((r, i) => r.searches.length ? i : -1).filter(i => i >= 0);
let searchRun = searchRuns.length ? searchRuns[0] : -1;
const views = runs.map(r => {
  const div = document.createElement("div"); div.className = "view";
  const c = document.createElement("canvas"); const l = document.createElement("div"); l.className = "label"; l.textContent = r.title;
  div.appendChild(c); div.appendChild(l); $("views").appendChild(div);
  return { run: r, canvas: c, ctx: c.getContext("2d"), P: null };
});
let playing = true, t = 0, yaw = 0.6, pitch = 0.6, zoom = 1, last = performance.now();
let focus = 0, open = null, shownKey = "", listKey = "";
function setPlaying(p) { playing = p; playBtn.textContent = playing ? "Pause" : "Play"; }
function curFrame() { return clamp(Math.floor(t), 0, nFrames - 1); }
function goTo(frame) { setPlaying(false); t = clamp(frame, 0, nFrames - 1); draw(); }
playBtn.onclick = () => setPlaying(!playing);
$("back").onclick = () => goTo(curFrame() - 1);
$("fwd").onclick = () => goTo(curFrame() + 1);
scrub.oninput = () => { t = Number(scrub.value); draw(); };
who.onchange = () => { if (Number(who.value) >= 0) focus = Number(who.value); draw(); };
camSel.onchange = () => draw();
drawSel.onchange = () => draw();
speedSel.onchange = () => draw();
// Controls give the keys back once used (← → step frames, space plays).
document.querySelectorAll("header button").forEach(b => b.addEventListener("click", () => b.blur()));
[who, camSel, speedSel, drawSel].forEach(s => s.addEventListener("change", () => s.blur()));
window.addEventListener("keydown", e => {
  const tag = e.target && e.target.tagName;
  if (tag === "SELECT" || tag === "INPUT") return;
  if (e.key === "ArrowLeft") { goTo(curFrame() - 1); e.preventDefault(); }
  else if (e.key === "ArrowRight") { goTo(curFrame() + 1); e.preventDefault(); }
  else if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
});
let drag = null, moved = 0;
$("views").addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; moved = 0; });
window.addEventListener("mouseup", e => {
  if (drag && moved < 4) pick(e);
  drag = null;
});
window.addEventListener("mousemove", e => {
  if (!drag) return;
  moved += Math.abs(e.clientX - drag[0]) + Math.abs(e.clientY - drag[1]);
  yaw += (e.clientX - drag[0]) * 0.01; pitch = clamp(pitch + (e.clientY - drag[1]) * 0.01, 0.05, 1.5);
  drag = [e.clientX, e.clientY]; draw();
});
$("views").addEventListener("wheel", e => { zoom = clamp(zoom * (e.deltaY > 0 ? 1.1 : 0.9), 0.05, 20); e.preventDefault(); draw(); }, { passive: false });
window.addEventListener("resize", () => draw());
// Clicking a character shows it in the panel (and selects it when one is selected).
function pick(e) {
  const v = views.find(v => v.canvas === e.target); if (!v || !v.P) return;
  const rect = v.canvas.getBoundingClientRect(), mx = e.clientX - rect.left, my = e.clientY - rect.top;
  const chars = v.run.frames[curFrame()]; let best = -1, bd = 40;
  chars.forEach((ch, c) => {
    for (const y of [0.1, 0.9, 1.6]) { const p = v.P([ch.r[0], ch.r[1] + y, ch.r[2]]); if (p) { const d = Math.hypot(p[0] - mx, p[1] - my); if (d < bd) { bd = d; best = c; } } }
  });
  if (best < 0) return;
  focus = best; if (Number(who.value) >= 0) who.value = String(best);
  draw();
}
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
// The camera: with "all", far enough that every character (its root and 1.8 m above it, in
// every run) fits the view; with one selected, following it.
function camera(v, frame) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, v.canvas.clientWidth), h = Math.max(1, v.canvas.clientHeight);
  const W = Math.round(w * dpr), H = Math.round(h * dpr);
  if (v.canvas.width !== W || v.canvas.height !== H) { v.canvas.width = W; v.canvas.height = H; }
  v.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  const p = camSel.value === "top" ? 1.5 : pitch;
  const f = [-Math.cos(p) * Math.sin(yaw), -Math.sin(p), -Math.cos(p) * Math.cos(yaw)];
  const r = norm(cross(f, [0, 1, 0])), u = cross(r, f);
  const focal = 1.1 * Math.min(w, h);
  const sel = Number(who.value);
  let c, d;
  if (sel >= 0) {
    const ch = runs[0].frames[frame][sel];
    c = [ch.r[0], ch.r[1] + 0.9, ch.r[2]]; d = 6 * zoom;
  } else {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    runs.forEach(run => run.frames[frame].forEach(ch => { for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], ch.r[k]); hi[k] = Math.max(hi[k], ch.r[k]); } }));
    hi[1] += 1.8;
    c = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
    const mw = Math.max(20, w / 2 - 24), mh = Math.max(20, h / 2 - 24);
    d = 2;
    for (const x of [lo[0], hi[0]]) for (const y of [lo[1], hi[1]]) for (const z of [lo[2], hi[2]]) {
      const q = [x - c[0], y - c[1], z - c[2]], a = dot(q, r), b = dot(q, u), depth = dot(q, f);
      d = Math.max(d, focal * Math.abs(a) / mw - depth, focal * Math.abs(b) / mh - depth, 0.5 - depth);
    }
    d *= zoom;
  }
  const eye = [c[0] - d * f[0], c[1] - d * f[1], c[2] - d * f[2]];
  const P = pt => {
    const q = [pt[0] - eye[0], pt[1] - eye[1], pt[2] - eye[2]];
    const z = dot(q, f); if (z < 0.1) return null;
    return [w / 2 + focal * dot(q, r) / z, h / 2 - focal * dot(q, u) / z];
  };
  P.cam = { eye, f, u, r, focal, w, h, dpr };
  return P;
}
// Skinned characters (DATA.mesh: the run's database came from glTF): three.js draws each
// character's mesh in a WebGL canvas under the 2D one, its joint nodes posed from the run
// (run.skin[c]: node indices and, per shown frame and joint, a rotation as four i16 and a
// translation as three f32), through the same camera.
const MESH = { ready: false };
function bytesOf(b64) { const s = atob(b64), out = new Uint8Array(s.length); for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i); return out; }
function loadMeshes() {
  if (!DATA.mesh) return;
  const T3 = window.FFThree;
  if (!T3) { window.__viewerErrors.push("the mesh library is missing"); return; }
  $("drawLabel").hidden = false;
  runs.forEach(run => (run.skin || []).forEach(s => { s.view = new DataView(bytesOf(s.data).buffer); s.data = null; }));
  const fail = e => { const m = "the character's glTF: " + (e && e.message ? e.message : e); window.__viewerErrors.push(m); $("status").textContent = "error: " + m; document.body.dataset.errors = String(window.__viewerErrors.length); };
  try {
    // Images through <img> elements (a resource load, which headless browsers wait for)
    // rather than createImageBitmap.
    const loader = new T3.GLTFLoader().register(parser => { parser.textureLoader = new T3.TextureLoader(parser.options.manager); return { name: "footfall_images" }; });
    loader.parse(bytesOf(DATA.mesh.glb).buffer, "", gltf => {
      const byNode = [];
      gltf.scene.traverse(o => { const a = gltf.parser.associations.get(o); if (a && a.nodes !== undefined) byNode[a.nodes] = o; });
      const original = []; gltf.scene.traverse(o => original.push(o));
      views.forEach(v => {
        const canvas = document.createElement("canvas");
        v.canvas.parentNode.insertBefore(canvas, v.canvas); v.canvas.classList.add("over");
        const renderer = new T3.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
        renderer.setClearColor(0x1d2027, 1);
        const scene = new T3.Scene();
        scene.add(new T3.HemisphereLight(0xeef4ff, 0x30343c, 2.2));
        const sun = new T3.DirectionalLight(0xffffff, 1.8); sun.position.set(3, 8, 4); scene.add(sun);
        const chars = (v.run.skin || []).map(s => {
          const copy = T3.cloneSkinned(gltf.scene), twin = new Map(); let k = 0;
          copy.traverse(o => { twin.set(original[k++], o); o.frustumCulled = false; });
          const group = new T3.Group(); group.scale.setScalar(DATA.mesh.scale); group.add(copy); scene.add(group);
          return { group, nodes: s.nodes.map(n => twin.get(byNode[n]) || null), skin: s };
        });
        v.gl = { canvas, renderer, scene, chars, camera: new T3.PerspectiveCamera(40, 1, 0.05, 5000) };
      });
      MESH.ready = true; document.body.dataset.mesh = "ready"; shownKey = ""; draw();
    }, fail);
  } catch (e) { fail(e); }
}
// Poses every character of view `v` at shown frame `frame` and renders them.
function drawMeshes(v, frame, P) {
  const g = v.gl, show = drawSel.value !== "skeleton";
  g.chars.forEach(ch => {
    const J = ch.nodes.length, at = frame * J * 20, dv = ch.skin.view;
    ch.group.visible = show && at + J * 20 <= dv.byteLength;
    if (!ch.group.visible) return;
    ch.nodes.forEach((o, j) => {
      if (!o) return;
      const b = at + 20 * j;
      o.quaternion.set(dv.getInt16(b, true), dv.getInt16(b + 2, true), dv.getInt16(b + 4, true), dv.getInt16(b + 6, true)).normalize();
      o.position.set(dv.getFloat32(b + 8, true), dv.getFloat32(b + 12, true), dv.getFloat32(b + 16, true));
    });
  });
  const c = P.cam, cam = g.camera;
  cam.aspect = c.w / c.h; cam.fov = 2 * Math.atan(c.h / 2 / c.focal) * 180 / Math.PI;
  cam.position.set(c.eye[0], c.eye[1], c.eye[2]); cam.up.set(c.u[0], c.u[1], c.u[2]);
  cam.lookAt(c.eye[0] + c.f[0], c.eye[1] + c.f[1], c.eye[2] + c.f[2]); cam.updateProjectionMatrix();
  g.renderer.setPixelRatio(c.dpr); g.renderer.setSize(c.w, c.h, false);
  g.renderer.render(g.scene, cam);
}
// Of world points, how many the mesh covers in view `v` (a pixel unlike the background
// within 2 pixels: a joint on the mesh's surface counts).
function meshCovers(v, pts) {
  const gl = v.gl.renderer.getContext(), c = v.P.cam, px = new Uint8Array(4 * 25); let k = 0;
  for (const pt of pts) {
    const p = v.P(pt); if (!p) continue;
    const x = Math.round(p[0] * c.dpr) - 2, y = Math.round(gl.drawingBufferHeight - 1 - p[1] * c.dpr) - 2;
    if (x < 0 || y < 0 || x + 5 > gl.drawingBufferWidth || y + 5 > gl.drawingBufferHeight) continue;
    gl.readPixels(x, y, 5, 5, gl.RGBA, gl.UNSIGNED_BYTE, px);
    for (let i = 0; i < 25; i++) if (Math.abs(px[4 * i] - 0x1d) + Math.abs(px[4 * i + 1] - 0x20) + Math.abs(px[4 * i + 2] - 0x27) > 12) { k++; break; }
  }
  return k;
}
function line(ctx, P, a, b) { const p = P(a), q = P(b); if (!p || !q) return; ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke(); }
// A polyline through world points (broken where a point is behind the camera), into the current path.
function poly(ctx, P, pts) {
  let on = false;
  for (const pt of pts) { const p = P(pt); if (!p) { on = false; continue; } if (on) ctx.lineTo(p[0], p[1]); else { ctx.moveTo(p[0], p[1]); on = true; } }
}
function clipOf(run, g) {
  const cl = run.clips; if (g === null || g === undefined || !cl.length) return ["?", 0];
  let a = 0, b = cl.length - 1;
  while (a < b) { const m = (a + b + 1) >> 1; if (cl[m][1] <= g) a = m; else b = m - 1; }
  return [cl[a][0], g - cl[a][1]];
}
function clipText(run, g) { if (g === null || g === undefined) return "—"; const [n, k] = clipOf(run, g); return n + ":" + k; }
// The character's last search at or before simulation frame `sf` (deferred ones skipped unless `any`), its index.
function lastSearch(run, c, sf, any) {
  const list = run.byChar[c] || []; let found = -1;
  for (const i of list) { const s = run.searches[i]; if (s.f > sf) break; if (any || s.o !== "deferred") found = i; }
  return found;
}
function nextSearch(run, c, sf) {
  for (const i of run.byChar[c] || []) { const s = run.searches[i]; if (s.f > sf && s.o !== "deferred") return i; }
  return -1;
}
function drawView(v, frame) {
  const ctx = v.ctx, P = camera(v, frame), run = v.run;
  v.P = P;
  if (MESH.ready && v.gl) drawMeshes(v, frame, P);
  const skeletons = !(MESH.ready && v.gl) || drawSel.value !== "mesh";
  ctx.clearRect(0, 0, v.canvas.width, v.canvas.height);
  // Terrain: a line every metre, through every grid point.
  ctx.strokeStyle = "#2f3440"; ctx.lineWidth = 1; ctx.beginPath();
  for (let j = 0; j < T.nz; j += 2) { const row = []; for (let i = 0; i < T.nx; i++) row.push([T.x0 + i * T.cell, T.h[j * T.nx + i], T.z0 + j * T.cell]); poly(ctx, P, row); }
  for (let i = 0; i < T.nx; i += 2) { const col = []; for (let j = 0; j < T.nz; j++) col.push([T.x0 + i * T.cell, T.h[j * T.nx + i], T.z0 + j * T.cell]); poly(ctx, P, col); }
  ctx.stroke();
  const sel = Number(who.value), sf = frame * STEP;
  run.ground.forEach((p, c) => {
    ctx.strokeStyle = sel < 0 || sel === c ? "#81c784" : "#3d5c3e"; ctx.lineWidth = 2;
    ctx.beginPath(); poly(ctx, P, p); ctx.stroke();
  });
  // The focused character's last search: the desired trajectory against the chosen frame's.
  const li = lastSearch(run, focus, sf, false);
  if (li >= 0) {
    const s = run.searches[li];
    const lift = q => [q[0], ground(q[0], q[1]) + 0.03, q[1]];
    const traj = (pts, colour, dash) => {
      if (!pts.length) return;
      const world = [s.o0].concat(pts).map(lift);
      ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 2; ctx.setLineDash(dash);
      ctx.beginPath(); poly(ctx, P, world); ctx.stroke(); ctx.setLineDash([]);
      world.slice(1).forEach(q => { const p = P(q); if (p) { ctx.beginPath(); ctx.arc(p[0], p[1], 3, 0, 7); ctx.fill(); } });
    };
    traj(s.m, COL.matched, []);
    traj(s.d, COL.desired, [6, 4]);
  }
  const chars = run.frames[frame];
  chars.forEach((ch, c) => {
    const dim = sel >= 0 && sel !== c;
    if (c === focus) {
      const p = P([ch.r[0], ground(ch.r[0], ch.r[2]) + 0.02, ch.r[2]]);
      if (p) { ctx.strokeStyle = "#9cf"; ctx.lineWidth = 1.5; ctx.beginPath(); ctx.ellipse(p[0], p[1], 16, 7, 0, 0, 7); ctx.stroke(); }
    }
    if (ch.j && skeletons) {
      const par = run.parents[ch.s];
      ctx.strokeStyle = dim ? "#666" : "#e8e8e8"; ctx.lineWidth = dim ? 1.5 : 2.5;
      ctx.beginPath();
      for (let k = 0; k < par.length; k++) if (par[k] >= 0) {
        const a = P([ch.j[3 * k], ch.j[3 * k + 1], ch.j[3 * k + 2]]), b = P([ch.j[3 * par[k]], ch.j[3 * par[k] + 1], ch.j[3 * par[k] + 2]]);
        if (a && b) { ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); }
      }
      ctx.stroke();
    }
    for (let k = 0; k < run.legs; k++) {
      const f = ch.f.slice(10 * k, 10 * k + 10), flags = f[7];
      const p = P([f[0], f[1], f[2]]);
      if (p) {
        const faults = [];
        if (flags & PENETRATES) faults.push(COL.pen);
        if (flags & FLOATS) faults.push(COL.float);
        if (flags & SLIDES) faults.push(COL.slide);
        const rad = (dim ? 2.5 : 4) + (faults.length ? 2 : 0);
        ctx.fillStyle = faults.length ? faults[0] : f[3] > 0.5 ? COL.planted : COL.air;
        ctx.beginPath(); ctx.arc(p[0], p[1], rad, 0, 7); ctx.fill();
        if (faults.length > 1) { ctx.strokeStyle = faults[1]; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(p[0], p[1], rad + 2, 0, 7); ctx.stroke(); }
      }
      const q = P([f[4], f[5], f[6]]);
      if (q && f[3] < 0.5) { ctx.strokeStyle = "#ffb74d"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(q[0] - 5, q[1] - 5); ctx.lineTo(q[0] + 5, q[1] + 5); ctx.moveTo(q[0] + 5, q[1] - 5); ctx.lineTo(q[0] - 5, q[1] + 5); ctx.stroke(); }
    }
  });
}
function framesAgo(k) { return plural(k, "frame", "frames") + " (" + (k * simDt).toFixed(2) + " s)"; }
function feetText(run, ch) {
  const parts = [];
  for (let k = 0; k < run.legs; k++) {
    const f = ch.f.slice(10 * k, 10 * k + 10), flags = f[7];
    if (f[3] < 0.5 && !flags) continue;
    let s = esc(run.legNames[k]) + " ";
    if (f[8] !== null) s += fmt(Math.abs(f[8]) * 1000, 1) + " mm " + (f[8] >= 0 ? "up" : "down");
    if (f[9] !== null) s += ", slid " + fmt(f[9] * 1000, 2) + " mm";
    if (flags & FLOATS) s += ' <span class="fault-float">float</span>';
    if (flags & SLIDES) s += ' <span class="fault-slide">slide</span>';
    if (flags & PENETRATES) s += ' <span class="fault-pen">penetration</span>';
    parts.push(s);
  }
  return parts.length ? parts.join("<br>") : "—";
}
function panel(frame) {
  const sf = frame * STEP, name = runs[0].names[focus] || "";
  let h = "<h2>" + esc(name) + (Number(who.value) < 0 ? ' <span class="muted">(click a character to show another)</span>' : "") + "</h2><table><tr><th></th>" + runs.map(r => "<th>" + esc(r.title) + "</th>").join("") + "</tr>";
  const row = (label, cell) => { h += "<tr><th>" + label + "</th>" + runs.map((r, i) => "<td>" + cell(r, i) + "</td>").join("") + "</tr>"; };
  const ch = r => r.frames[frame][focus];
  row("clip", r => '<span class="clip">' + esc(clipOf(r, ch(r).p)[0]) + "</span>");
  row("clip frame", r => String(clipOf(r, ch(r).p)[1]));
  row("planted", r => { const p = []; for (let k = 0; k < r.legs; k++) if (ch(r).f[10 * k + 3] > 0.5) p.push(esc(r.legNames[k])); return p.length ? p.join(", ") : "none"; });
  row('<span title="planted feet: the lowest sole point above (up) or below (down) the ground, its slide since the frame before">soles</span>', r => feetText(r, ch(r)));
  const recorded = runs.some(r => r.recorded);
  if (recorded) {
    row("last search", r => {
      if (!r.recorded) return '<span class="muted">not recorded</span>';
      const i = lastSearch(r, focus, sf, false); if (i < 0) return "none yet";
      const s = r.searches[i];
      const deferred = (r.byChar[focus] || []).filter(j => r.searches[j].f > s.f && r.searches[j].f <= sf && r.searches[j].o === "deferred").length;
      return '<span class="o-' + s.o + '">' + s.o + "</span>, " + framesAgo(sf - s.f) + " ago" + (deferred ? ", then deferred " + plural(deferred, "time", "times") : "");
    });
    row("next search", r => { if (!r.recorded) return "—"; const i = nextSearch(r, focus, sf); return i < 0 ? "none before the end" : "in " + framesAgo(r.searches[i].f - sf); });
  }
  if (!recorded) row("last transition", r => { const tf = (r.transitions[focus] || []).filter(f => f <= sf); return tf.length ? framesAgo(sf - tf[tf.length - 1]) + " ago" : "none yet"; });
  h += "</table>";
  $("panel").innerHTML = h;
  h = "";
  if (runs.some(r => r.metrics)) {
    const m = runs.find(r => r.metrics).metrics;
    h += "<h3>" + esc(name) + ", over the whole run</h3><table><tr><th></th>" + runs.map(r => '<th class="n">' + esc(r.title) + "</th>").join("") + "</tr>";
    m.rows.forEach((lu, k) => {
      h += "<tr><th>" + esc(lu[0]) + ' <span class="muted">' + esc(lu[1]) + "</span></th>" + runs.map(r => '<td class="n">' + (r.metrics ? fmt(r.metrics.values[k][focus], lu[1] === "count" ? 0 : 2) : "—") + "</td>").join("") + "</tr>";
    });
    h += "</table>";
  }
  $("metrics").innerHTML = h;
}
function reveal(L, tr) { if (tr.offsetTop < L.scrollTop || tr.offsetTop + tr.offsetHeight > L.scrollTop + L.clientHeight) L.scrollTop = Math.max(0, tr.offsetTop - L.clientHeight / 2); }
let revealOpen = false;
function list(frame) {
  const key = focus + "/" + searchRun;
  const sf = frame * STEP, L = $("list");
  if (key !== listKey) {
    listKey = key;
    $("searches-title").textContent = "searches of " + (runs[0].names[focus] || "");
    $("search-run").innerHTML = searchRuns.length > 1 ? "<label>run <select id=\"srun\">" + searchRuns.map(i => "<option value=\"" + i + "\"" + (i === searchRun ? " selected" : "") + ">" + esc(runs[i].title) + "</option>").join("") + "</select></label>" : "";
    const sr = $("srun"); if (sr) sr.onchange = () => { searchRun = Number(sr.value); open = null; draw(); };
    if (searchRun < 0) { L.innerHTML = '<p class="muted">No searches recorded (footfall simulate … --debug --html records them).</p>'; return; }
    const run = runs[searchRun];
    let h = '<table><tr><th class="n">frame</th><th>outcome</th><th>chosen clip:frame</th></tr>';
    for (const i of run.byChar[focus] || []) {
      const s = run.searches[i];
      h += '<tr class="s" data-i="' + i + '" title="' + (s.f * simDt).toFixed(2) + ' s"><td class="n">' + s.f + '</td><td class="o-' + s.o + '">' + s.o + "</td><td>" + esc(clipText(run, s.x)) + "</td></tr>";
    }
    L.innerHTML = h + "</table>";
    L.querySelectorAll("tr.s").forEach(tr => tr.onclick = () => openSearch(searchRun, Number(tr.dataset.i)));
  }
  if (searchRun < 0) return;
  const cur = lastSearch(runs[searchRun], focus, sf, true);
  L.querySelectorAll("tr.s").forEach(tr => {
    const i = Number(tr.dataset.i);
    tr.classList.toggle("open", !!open && open.run === searchRun && open.i === i);
    if ((i === cur) !== tr.classList.contains("cur")) { tr.classList.toggle("cur", i === cur); if (i === cur) reveal(L, tr); }
  });
  if (revealOpen) {
    revealOpen = false;
    const tr = L.querySelector("tr.open"); if (tr) reveal(L, tr);
  }
}
function openSearch(r, i) {
  const s = runs[r].searches[i]; if (!s) return;
  open = { run: r, i: i }; searchRun = r; focus = s.c; revealOpen = true;
  if (Number(who.value) >= 0) who.value = String(s.c);
  goTo(Math.ceil(s.f / STEP));
}
function detail() {
  if (!open) { $("detail").innerHTML = searchRun >= 0 ? '<p class="muted">Click a search to see its cost by feature group, the cost of continuing, the filter and the runners-up.</p>' : ""; return; }
  const run = runs[open.run], s = run.searches[open.i];
  let h = "<h2>search at frame " + s.f + " (" + (s.f * simDt).toFixed(2) + ' s): <span class="o-' + s.o + '">' + s.o + '</span> <span class="muted">' + esc(run.names[s.c]) + ", " + esc(run.title) + "</span></h2><table>";
  h += "<tr><th>playing → chosen</th><td>" + esc(clipText(run, s.p)) + " → " + esc(clipText(run, s.x)) + "</td></tr>";
  h += "<tr><th>cost</th><td>" + (s.cost === null ? "—" : fmtCost(s.cost) + (s.x !== null && s.x !== s.p ? ' <span class="muted">with the transition cost</span>' : "")) + "</td></tr>";
  h += "<tr><th>continue cost</th><td>" + (s.cc === null ? '∞ <span class="muted">(continuing not allowed)</span>' : fmtCost(s.cc)) + "</td></tr>";
  h += "<tr><th>request</th><td>" + (s.fo ? "forced" : "not forced") + ", waited " + plural(s.w, "frame", "frames") + ", " + (s.e ? "exact" : "cut short by the budget") + "</td></tr>";
  h += "<tr><th>filter</th><td>" + esc(s.fi) + (s.rl > 0 ? ' <span class="muted">(relaxed by ' + plural(s.rl, "condition", "conditions") + " after finding nothing)</span>" : "") + "</td></tr></table>";
  h += '<h3>cost by feature group</h3><table class="groups"><tr><th>group</th><th class="n">chosen</th><th class="n">playing</th><th></th></tr>';
  let top = 0, sc = 0, sp = 0;
  s.g.forEach(g => { if (g) { top = Math.max(top, g[0] || 0, g[1] || 0); sc += g[0] || 0; sp += g[1] || 0; } });
  run.groups.forEach((name, k) => {
    const g = s.g[k] || [null, null];
    const bar = (v, c) => '<div class="bar" style="width:' + (top > 0 && v ? Math.max(1, 90 * v / top) : 0).toFixed(1) + "px;background:" + c + '"></div>';
    h += "<tr><td>" + esc(name) + '</td><td class="n">' + (g[0] === null ? "—" : fmtCost(g[0])) + '</td><td class="n">' + (g[1] === null ? "—" : fmtCost(g[1])) + '</td><td class="bars">' + bar(g[0], "#ffb74d") + bar(g[1], "#78909c") + "</td></tr>";
  });
  h += '<tr><th>sum</th><td class="n">' + (s.x === null ? "—" : fmtCost(sc)) + '</td><td class="n">' + fmtCost(sp) + '</td><td class="muted">chosen / playing</td></tr></table>';
  h += '<h3>candidates (reference scan, cheapest first)</h3><table class="candidates"><tr><th>clip:frame</th><th class="n">cost</th></tr>';
  if (!s.k.length) h += '<tr><td class="muted">none passed the filter</td><td></td></tr>';
  s.k.forEach(k => { h += "<tr><td>" + esc(clipText(run, k[0])) + (k[0] === s.x ? ' <span class="muted">chosen</span>' : "") + '</td><td class="n">' + fmtCost(k[1]) + "</td></tr>"; });
  $("detail").innerHTML = h + "</table>";
  if (detailShown !== open.run + ":" + open.i) {
    // Scroll the side panel to show as much of the breakdown as fits, its top first.
    detailShown = open.run + ":" + open.i;
    requestAnimationFrame(() => {
      const A = document.querySelector("aside"), d = $("detail").getBoundingClientRect(), a = A.getBoundingClientRect();
      if (d.bottom > a.bottom) A.scrollTop += Math.min(d.bottom - a.bottom, d.top - a.top);
    });
  }
}
let detailShown = "";
function checksum(v) { const d = v.ctx.getImageData(0, 0, v.canvas.width, v.canvas.height).data; let h = 0; for (let i = 0; i < d.length; i += 7) h = (h * 31 + d[i]) >>> 0; return h; }
function draw() {
  if (!nFrames || !nChars) { $("status").textContent = "nothing recorded to show"; return; }
  const frame = curFrame();
  views.forEach(v => drawView(v, frame));
  scrub.value = String(frame);
  $("time").textContent = (frame * dt).toFixed(2) + " s · frame " + frame * STEP;
  const key = frame + "/" + focus + "/" + who.value + "/" + (open ? open.run + ":" + open.i : "");
  if (key !== shownKey) { shownKey = key; panel(frame); list(frame); detail(); }
  const b = document.body.dataset;
  b.frame = String(frame * STEP); b.focus = runs[0].names[focus] || ""; b.speed = speedSel.value;
  b.clip = clipOf(runs[0], runs[0].frames[frame][focus].p)[0];
  // How many of the first run's characters the first view shows (the camera fits them all).
  const v0 = views[0], w = v0.canvas.clientWidth, h = v0.canvas.clientHeight;
  b.sideScroll = String(document.querySelector("aside").scrollTop);
  b.rootsInView = runs[0].frames[frame].filter(ch => { const p = v0.P([ch.r[0], ch.r[1], ch.r[2]]); return p && p[0] >= 0 && p[0] <= w && p[1] >= 0 && p[1] <= h; }).length + "/" + nChars;
  if (!playing) b.canvas = views.map(checksum).join(",");
  // With meshes, paused: how many of the focused character's joints its mesh covers in the
  // first view, and how many of four points a metre to its sides (it should cover none).
  const ch0 = runs[0].frames[frame][focus];
  if (!playing && MESH.ready && v0.gl && ch0 && ch0.j) {
    const joints = []; for (let k = 0; k + 2 < ch0.j.length; k += 3) joints.push([ch0.j[k], ch0.j[k + 1], ch0.j[k + 2]]);
    const r = v0.P.cam.r, side = [];
    for (const s of [-1.2, 1.2]) for (const y of [0.3, 1.0]) side.push([ch0.r[0] + s * r[0], ch0.r[1] + y, ch0.r[2] + s * r[2]]);
    b.meshCover = meshCovers(v0, joints) + "/" + joints.length;
    b.meshBeside = meshCovers(v0, side) + "/" + side.length;
  }
  window.__framesDrawn++;
}
function tick(now) {
  const el = (now - last) / 1000; last = now;
  // Paused, nothing moves: the controls redraw when they change something.
  if (playing && nFrames > 1) { t += el / dt * Number(speedSel.value); if (t >= nFrames) t = 0; draw(); }
  requestAnimationFrame(tick);
}
// The URL's fragment: #frame=N (simulation frame; pauses), char=NAME|index (selects),
// focus=NAME|index (the panel only), run=K (whose searches are listed), search=N (opens the
// character's search at simulation frame N), cam=top|orbit, speed=0.25|0.5|1|2,
// draw=mesh|both|skeleton, zoom=Z (the camera's distance, times).
function character(v) { const i = runs[0].names.indexOf(v); const k = i >= 0 ? i : Number(v); return Number.isInteger(k) && k >= 0 && k < nChars ? k : -1; }
function applyHash() {
  const q = new URLSearchParams(location.hash.slice(1));
  if (q.has("char")) { const c = character(q.get("char")); if (c >= 0) { who.value = String(c); focus = c; } }
  if (q.has("focus")) { const c = character(q.get("focus")); if (c >= 0) focus = c; }
  if (q.has("cam")) camSel.value = q.get("cam") === "top" ? "top" : "orbit";
  if (q.has("zoom") && Number(q.get("zoom")) > 0) zoom = clamp(Number(q.get("zoom")), 0.05, 20);
  if (q.has("draw") && [...drawSel.options].some(o => o.value === q.get("draw"))) drawSel.value = q.get("draw");
  if (q.has("speed") && [...speedSel.options].some(o => o.value === q.get("speed"))) speedSel.value = q.get("speed");
  if (q.has("run") && searchRuns.includes(Number(q.get("run")))) searchRun = Number(q.get("run"));
  if (q.has("frame")) goTo(Math.round(Number(q.get("frame")) / STEP) || 0);
  if (q.has("search") && searchRun >= 0) {
    const want = Number(q.get("search")), run = runs[searchRun];
    let best = -1;
    for (const i of run.byChar[focus] || []) if (best < 0 || Math.abs(run.searches[i].f - want) < Math.abs(run.searches[best].f - want)) best = i;
    if (best >= 0) openSearch(searchRun, best);
  }
}
window.addEventListener("hashchange", () => { applyHash(); draw(); });
// Self-check (read by the browser test): draw two frames, compare pixels; exercise the
// controls once; then put every control back as it was.
(function selfCheck() {
  const saved = { who: who.value, cam: camSel.value, speed: speedSel.value, focus: focus };
  t = 0; draw(); const a = checksum(views[0]);
  t = Math.floor(nFrames / 2); draw(); const b = checksum(views[0]);
  who.value = "0"; camSel.value = "top"; t = nFrames - 1; draw();
  who.value = saved.who; camSel.value = saved.cam; speedSel.value = saved.speed; focus = saved.focus;
  t = 0; shownKey = "";
  document.body.dataset.pixelsChanged = String(a !== b);
  document.body.dataset.frames = String(nFrames);
  applyHash();
  draw();
  setTimeout(() => { document.body.dataset.errors = String(window.__viewerErrors.length); document.body.dataset.framesDrawn = String(window.__framesDrawn); }, 500);
})();
$("status").textContent = runs.length + " runs, " + plural(nChars, "character", "characters") + ", " + nFrames + " frames shown" + (STEP > 1 ? " (one in " + STEP + " simulated frames)" : "") + ". Drag to orbit, wheel to zoom, click a character to inspect it, ← → step a frame, space plays. The address takes #frame=N&char=NAME&search=N.";
loadMeshes();
requestAnimationFrame(tick);
</script></body></html>
"##;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::ground::FlatGround;

    /// One one-legged character over two frames: (planted, heel, toe) at each.
    fn recording(frames: [(bool, Vec3, Vec3); 2]) -> Recording {
        Recording {
            dt: 1.0 / 60.0,
            legs: 1,
            names: vec!["a".into()],
            frames: 2,
            feet: frames
                .iter()
                .map(|&(p, h, _)| [h.x, h.y, h.z, 0.0, f32::from(u8::from(p)), 0.0])
                .collect(),
            soles: frames.iter().map(|&(_, h, t)| [h, t]).collect(),
            ..Recording::default()
        }
    }

    #[test]
    fn feet_float_slide_and_penetrate_by_the_thresholds() {
        let ground = FlatGround { height: 0.0 };
        let toe = |x: f32, y: f32| Vec3::new(x + 0.2, y, 0.0);
        let state = |frames| {
            let rec = recording(frames);
            foot_state(&rec, &ground, 1, 0, 0)
        };
        let still = (true, Vec3::ZERO, toe(0.0, 0.0));
        // Floating: planted, the lowest sole point over 1 cm up; not when in the air.
        let up = |y: f32| (true, Vec3::new(0.0, y, 0.0), toe(0.0, y + 0.01));
        assert_eq!(state([up(0.011), up(0.011)]).0 & FLOATS, FLOATS);
        assert_eq!(state([up(0.009), up(0.009)]).0 & FLOATS, 0);
        let air = (false, Vec3::new(0.0, 0.05, 0.0), toe(0.0, 0.05));
        assert_eq!(state([air, air]).0, 0);
        // Penetrating: any sole point over 1 cm down, planted or not.
        let (flags, lowest, _) = state([still, (false, Vec3::ZERO, toe(0.0, -0.011))]);
        assert_eq!(flags, PENETRATES);
        assert!((lowest + 0.011).abs() < 1e-6);
        assert_eq!(state([still, (true, Vec3::ZERO, toe(0.0, -0.009))]).0, 0);
        // Sliding: planted at both frames, the sole point on the ground moved over 2 mm.
        let moved = |d: f32| (true, Vec3::new(d, 0.0, 0.0), toe(d, 0.0));
        let (flags, _, slide) = state([still, moved(0.0021)]);
        assert_eq!(flags, SLIDES);
        assert!((slide - 0.0021).abs() < 1e-6);
        assert_eq!(state([still, moved(0.0019)]).0, 0);
        // Landing is not sliding: the foot was in the air the frame before.
        let (flags, _, slide) = state([air, moved(0.05)]);
        assert_eq!(flags, 0);
        assert!(slide.is_nan());
        // Rolling onto the toe (the heel rises, the toe stays put) is not sliding either.
        let rolled = (true, Vec3::new(0.01, 0.03, 0.0), toe(0.0, 0.0));
        assert_eq!(state([still, rolled]).0, 0);
    }
}
