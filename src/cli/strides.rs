//! `footfall strides FILE.bvh`: stride analysis of one clip.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use footfall::Result;
use footfall::anim::stride::flags;
use footfall::offline::strides::{AnalysisOptions, ClipAnalysis, analyse};
use footfall::offline::{ImportOptions, ImportedClip, write_atomically};

pub struct Options {
    pub json: bool,
    pub csv: Option<PathBuf>,
    pub svg: Option<PathBuf>,
    pub scale: Option<f32>,
    pub rig: Option<PathBuf>,
}

pub fn run(file: &Path, o: Options) -> Result<()> {
    for out in o.csv.iter().chain(&o.svg) {
        footfall::offline::refuse_overwriting_input(out, &[file])?;
    }
    let mut clips = footfall::offline::import::import_named(
        file,
        &ImportOptions {
            scale_to_metres: o.scale,
            rig_file: o.rig,
            ..Default::default()
        },
    )?;
    if clips.len() > 1 {
        return Err(footfall::Error::InvalidArgument(format!(
            "{} has {} animations: name one, e.g. {}#{}",
            file.display(),
            clips.len(),
            file.display(),
            clips[0].clip.name.rsplit('#').next().unwrap_or("")
        )));
    }
    let clip = clips.remove(0);
    let a = analyse(&clip, &AnalysisOptions::default());
    if let Some(path) = &o.csv {
        write_atomically(path, csv(&clip, &a).as_bytes())?;
    }
    if let Some(path) = &o.svg {
        write_atomically(path, svg(&clip, &a).as_bytes())?;
    }
    if o.json {
        say!(
            "{}",
            footfall::error::to_json_pretty(&json(file, &clip, &a)?)?
        );
        return Ok(());
    }
    say!(
        "{}: {} frames at {:.1} fps{}",
        file.display(),
        clip.clip.frames(),
        clip.clip.fps(),
        if a.looping.is_some() { ", looping" } else { "" }
    );
    for (foot, leg) in clip.rig.legs.iter().enumerate() {
        let idx: Vec<usize> = (0..a.strides.len())
            .filter(|&i| a.strides.foot[i] as usize == foot)
            .collect();
        let full: Vec<usize> = idx
            .iter()
            .copied()
            .filter(|&i| a.strides.flags[i] & (flags::PARTIAL_START | flags::PARTIAL_END) == 0)
            .collect();
        let mean_len =
            full.iter().map(|&i| a.strides.length[i]).sum::<f32>() / full.len().max(1) as f32;
        let stationary = idx.iter().filter(|&&i| a.strides.is_stationary(i)).count();
        say!(
            "  {:12} {:3} plants, {:3} strides ({} full, {} stationary), mean stride {:.2} m",
            leg.name,
            a.plants[foot].len(),
            idx.len(),
            full.len(),
            stationary,
            mean_len
        );
        for p in &a.plants[foot] {
            say!(
                "      plant frames {:5}..{:<5} stance {:5}  at ({:7.3}, {:6.3}, {:7.3})  yaw {:7.1}°",
                p.start,
                p.end,
                p.stance,
                p.position.x,
                p.position.y,
                p.position.z,
                p.yaw.to_degrees()
            );
        }
    }
    Ok(())
}

/// Every number the JSON holds is finite (`json!` would write NaN as `null`).
fn check_numbers(clip: &ImportedClip, a: &ClipAnalysis) -> Result<()> {
    use footfall::error::check_finite;
    check_finite([("fps", clip.clip.fps())])?;
    for p in a.plants.iter().flatten() {
        let [x, y, z] = p.position.to_array().map(f64::from);
        check_finite([
            ("plant position", x),
            ("plant position", y),
            ("plant position", z),
        ])?;
        check_finite([("plant yaw", p.yaw as f64)])?;
    }
    let s = &a.strides;
    for i in 0..s.len() {
        check_finite(
            [
                ("stride length_m", s.length[i]),
                ("stride duration_s", s.duration[i]),
                ("stride events", s.lift[i]),
                ("stride events", s.off[i]),
                ("stride events", s.strike[i]),
                ("stride events", s.land[i]),
            ]
            .map(|(n, v)| (n, v as f64)),
        )?;
        for (name, fs) in [
            ("stride prev", s.prev[i]),
            ("stride next", s.next[i]),
            ("stride end_offset", s.end_offset[i]),
        ] {
            let [x, y, z] = fs.position.to_array().map(f64::from);
            check_finite([(name, x), (name, y), (name, z), (name, fs.yaw as f64)])?;
        }
    }
    Ok(())
}

fn json(file: &Path, clip: &ImportedClip, a: &ClipAnalysis) -> Result<serde_json::Value> {
    check_numbers(clip, a)?;
    let feet: Vec<serde_json::Value> = clip
        .rig
        .legs
        .iter()
        .enumerate()
        .map(|(foot, leg)| {
            let plants: Vec<_> = a.plants[foot]
                .iter()
                .map(|p| {
                    serde_json::json!({
                        "frame": p.start,
                        "end_frame": p.end,
                        "stance_frame": p.stance,
                        "land_frame": p.land,
                        "lift_frame": p.lift,
                        "position": p.position.to_array(),
                        "yaw": p.yaw,
                    })
                })
                .collect();
            let s = &a.strides;
            let strides: Vec<_> = (0..s.len())
                .filter(|&i| s.foot[i] as usize == foot)
                .map(|i| {
                    serde_json::json!({
                        "start": s.start[i],
                        "end": s.end[i],
                        "length_m": s.length[i],
                        "duration_s": s.duration[i],
                        "stationary": s.is_stationary(i),
                        "partial_start": s.flags[i] & flags::PARTIAL_START != 0,
                        "partial_end": s.flags[i] & flags::PARTIAL_END != 0,
                        "wraps": s.flags[i] & flags::WRAPS != 0,
                        "prev": { "position": s.prev[i].position.to_array(), "yaw": s.prev[i].yaw },
                        "next": { "position": s.next[i].position.to_array(), "yaw": s.next[i].yaw },
                        "end_offset": { "position": s.end_offset[i].position.to_array(), "yaw": s.end_offset[i].yaw },
                        "events": { "lift": s.lift[i], "off": s.off[i], "strike": s.strike[i], "land": s.land[i] },
                    })
                })
                .collect();
            serde_json::json!({ "name": leg.name, "plants": plants, "strides": strides })
        })
        .collect();
    Ok(serde_json::json!({
        "file": file.display().to_string(),
        "frames": clip.clip.frames(),
        "fps": clip.clip.fps(),
        "looping": a.looping.map(|l| serde_json::json!({ "period": l.period, "closed": l.closed })),
        "feet": feet,
    }))
}

fn csv(clip: &ImportedClip, a: &ClipAnalysis) -> String {
    let mut out = String::from(
        "frame,foot,stride,planted,progression,offset_x,offset_y,offset_z,rotation_offset,footbase_x,footbase_y,footbase_z,footbase_yaw\n",
    );
    for f in 0..clip.clip.frames() {
        for (foot, leg) in clip.rig.legs.iter().enumerate() {
            let s = a.trajectories.sample(foot, f);
            let planted = if s.flags & flags::PLANTED_PREV != 0 {
                "prev"
            } else if s.flags & flags::PLANTED_NEXT != 0 {
                "next"
            } else {
                ""
            };
            let fb = &a.footbase[foot];
            let _ = writeln!(
                out,
                "{f},{},{},{planted},{},{},{},{},{},{},{},{},{}",
                leg.name,
                a.trajectories.stride_of(foot, f),
                s.progression,
                s.offset.x,
                s.offset.y,
                s.offset.z,
                s.rotation_offset,
                fb.position[f].x,
                fb.position[f].y,
                fb.position[f].z,
                fb.yaw[f]
            );
        }
    }
    out
}

const COLOURS: [&str; 8] = [
    "#d62728", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// A top-down picture, seen from above: +Z up the page and +X to the left (so the left foot
/// is on the left and a right turn turns right), with axes in metres and a scale bar. The
/// root path, each foot's footbase path and its detected footsteps drawn as feet.
fn svg(clip: &ImportedClip, a: &ClipAnalysis) -> String {
    use footfall::sim::plots::Map;
    let mut pts: Vec<(f32, f32)> = clip
        .root_motion
        .position
        .iter()
        .map(|p| (p.x, p.z))
        .collect();
    for t in &a.footbase {
        pts.extend(t.position.iter().map(|p| (p.x, p.z)));
    }
    let map = Map::new(pts.into_iter(), 0.4, 900.0, true);
    let mut s = String::new();
    map.begin(
        &mut s,
        &format!(
            "{}: strides from above (feet where a plant was detected)",
            clip.clip.name
        ),
    );
    let poly = |points: &mut dyn Iterator<Item = (f32, f32)>| -> String {
        points
            .map(|(x, z)| format!("{:.1},{:.1}", map.px(x), map.pz(z)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(
        s,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#888\" stroke-width=\"1.5\" stroke-dasharray=\"6 4\"/>",
        poly(&mut clip.root_motion.position.iter().map(|p| (p.x, p.z)))
    );
    let y = map.legend_y();
    let _ = writeln!(
        s,
        "<line x1=\"10\" y1=\"{:.1}\" x2=\"34\" y2=\"{:.1}\" stroke=\"#888\" stroke-width=\"1.5\" stroke-dasharray=\"6 4\"/><text x=\"40\" y=\"{y:.1}\">root</text>",
        y - 4.0,
        y - 4.0
    );
    for (foot, leg) in clip.rig.legs.iter().enumerate() {
        let c = COLOURS[foot % COLOURS.len()];
        let _ = writeln!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"1\" opacity=\"0.6\"/>",
            poly(&mut a.footbase[foot].position.iter().map(|p| (p.x, p.z)))
        );
        let len = leg.foot_length.max(0.04);
        for p in &a.plants[foot] {
            // A foot: from the footbase (heel side) forward along its yaw.
            let (dx, dz) = (p.yaw.sin(), p.yaw.cos());
            let (ax, az) = (p.position.x, p.position.z);
            let (bx, bz) = (ax + dx * len, az + dz * len);
            let _ = writeln!(
                s,
                "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{c}\" stroke-width=\"{:.1}\" stroke-linecap=\"round\"/>",
                map.px(ax),
                map.pz(az),
                map.px(bx),
                map.pz(bz),
                (0.07 * map.scale).clamp(3.0, 30.0)
            );
            let _ = writeln!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2\" fill=\"black\"><title>{} frames {}-{}</title></circle>",
                map.px(ax),
                map.pz(az),
                leg.name,
                p.start,
                p.end
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{y:.0}\" fill=\"{c}\">{}: {} plants (thin line: footbase path)</text>",
            90 + 260 * foot,
            leg.name,
            a.plants[foot].len()
        );
    }
    s.push_str("</svg>\n");
    s
}
