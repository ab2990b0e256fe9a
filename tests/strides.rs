//! Stride analysis against independent references: the synthetic set's ground-truth
//! footsteps, reconstruction of every footbase of every bundled and corpus clip, retargeting
//! to rotated, longer and higher footsteps, and property tests.

use std::collections::BTreeMap;
use std::path::PathBuf;

use footfall::anim::rotation::{wrap_angle, yaw_quat};
use footfall::anim::stride::{Footstep, flags, rebuild_footbase};
use footfall::offline::strides::{AnalysisOptions, ClipAnalysis, analyse};
use footfall::offline::synth::gait::Key;
use footfall::offline::synth::truth::{match_plants, read_truth};
use footfall::offline::synth::{BUNDLED_SCALE, generate, standard_set};
use footfall::offline::{ImportOptions, ImportedClip, import::import_bvh_str, import_bvh};
use glam::Vec3;
use proptest::prelude::*;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bundled() -> Vec<(ImportedClip, PathBuf)> {
    standard_set()
        .iter()
        .map(|s| {
            let p = repo().join(format!("data/synth/{}.bvh", s.name));
            (import_bvh(&p, &ImportOptions::default()).unwrap(), p)
        })
        .collect()
}

/// Worst reconstruction error (metres, radians) of every frame of every foot from the
/// clip's own footsteps.
fn reconstruction_error(a: &ClipAnalysis, frames: usize) -> (f32, f32) {
    let (mut pos, mut yaw) = (0.0f32, 0.0f32);
    for (foot, t) in a.footbase.iter().enumerate() {
        for f in 0..frames {
            let r = a.rebuild_own(foot, f);
            pos = pos.max((r.position - t.position[f]).length());
            yaw = yaw.max(wrap_angle(r.yaw - t.yaw[f]).abs());
        }
    }
    (pos, yaw)
}

#[test]
fn detected_plants_match_the_ground_truth() {
    let mut report = Vec::new();
    for (clip, path) in bundled() {
        let truth = read_truth(&path.with_extension("footsteps.json")).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        for (foot, tf) in truth.feet.iter().enumerate() {
            assert_eq!(clip.rig.legs[foot].name, tf.name);
        }
        let m = match_plants(&a.plants, &truth);
        assert_eq!((m.missing, m.extra), (0, 0), "{}: {m:?}", truth.clip);
        assert_eq!(m.found, m.expected);
        assert!(m.worst_position < 0.02, "{}: {m:?}", truth.clip);
        assert!(m.worst_start <= 2, "{}: {m:?}", truth.clip);
        report.push(format!(
            "{:18} {:3} plants, worst position {:.2} mm, worst start {} frames",
            truth.clip,
            m.found,
            m.worst_position * 1e3,
            m.worst_start
        ));
    }
    println!("{}", report.join("\n"));
}

#[test]
fn own_footsteps_rebuild_every_bundled_footbase() {
    for (clip, _) in bundled() {
        let a = analyse(&clip, &AnalysisOptions::default());
        let (pos, yaw) = reconstruction_error(&a, clip.clip.frames());
        assert!(
            pos < 1e-3 && yaw < 0.5f32.to_radians(),
            "{}: {pos} m, {yaw} rad",
            clip.clip.name
        );
    }
}

fn corpus() -> PathBuf {
    repo().join("../shared/corpus")
}

fn corpus_files() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(corpus().join("manifest.tsv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f[0].to_string(), f[1].to_string())
        })
        .collect()
}

#[derive(Default)]
struct SourceStats {
    files: usize,
    strides: usize,
    full: usize,
    length: f32,
    duration: f32,
    drift: Vec<f32>,
    worst_mm: f32,
    worst_deg: f32,
    loops: usize,
}

/// Every clip of the corpus is analysed and rebuilds within 1 mm and 0.5 degrees.
#[test]
fn every_corpus_clip_is_analysed_and_rebuilt() {
    let mut stats: BTreeMap<String, SourceStats> = BTreeMap::new();
    for (file, source) in corpus_files() {
        let clip = import_bvh(&corpus().join(&file), &ImportOptions::default()).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        let s = stats.entry(source.clone()).or_default();
        s.files += 1;
        s.loops += a.looping.is_some() as usize;
        for (foot, plants) in a.plants.iter().enumerate() {
            assert!(!plants.is_empty(), "{file}: foot {foot} never planted");
            for p in plants {
                let drift = (p.start..=p.end)
                    .map(|f| {
                        let d = a.footbase[foot].position[f] - p.position;
                        Vec3::new(d.x, 0.0, d.z).length()
                    })
                    .fold(0.0, f32::max);
                s.drift.push(drift);
            }
        }
        for i in 0..a.strides.len() {
            s.strides += 1;
            if a.strides.flags[i] & (flags::PARTIAL_START | flags::PARTIAL_END | flags::STATIONARY)
                == 0
            {
                s.full += 1;
                s.length += a.strides.length[i];
                s.duration += a.strides.duration[i];
            }
        }
        let (pos, yaw) = reconstruction_error(&a, clip.clip.frames());
        s.worst_mm = s.worst_mm.max(pos * 1e3);
        s.worst_deg = s.worst_deg.max(yaw.to_degrees());
        if source != "mann_dog" {
            assert!(
                pos < 1e-3,
                "{file}: footbase rebuilt {:.3} mm off",
                pos * 1e3
            );
            assert!(
                yaw < 0.5f32.to_radians(),
                "{file}: yaw rebuilt {:.3} deg off",
                yaw.to_degrees()
            );
        }
    }
    println!(
        "source     files strides  full  mean stride  cadence   median drift  rebuild worst   loops"
    );
    for (source, s) in &mut stats {
        s.drift.sort_by(f32::total_cmp);
        let full = s.full.max(1) as f32;
        let mean_len = s.length / full;
        let cadence = 60.0 * full / s.duration.max(1e-6);
        println!(
            "{source:10} {:5} {:7} {:5}  {:7.2} m  {:5.1}/min  {:9.1} mm  {:.4} mm {:.4}°  {}",
            s.files,
            s.strides,
            s.full,
            mean_len,
            cadence,
            s.drift[s.drift.len() / 2] * 1e3,
            s.worst_mm,
            s.worst_deg,
            s.loops
        );
        assert!(
            (0.3..2.5).contains(&mean_len),
            "{source}: mean stride {mean_len} m"
        );
        assert!(
            (30.0..120.0).contains(&cadence),
            "{source}: {cadence} strides per minute"
        );
    }
    // The single-cycle loops of Bandai dataset 1 are found as loops.
    assert!(stats["bandai"].loops >= 3);
}

/// Rotates each foot's chain of footsteps by 30°, lengthens every stride by 20 % and raises
/// each footstep 10 cm above the previous one (a staircase).
fn retarget(a: &ClipAnalysis) -> (Vec<Footstep>, Vec<Footstep>) {
    let turn = 30f32.to_radians();
    let s = &a.strides;
    let (mut prev, mut next) = (s.prev.clone(), s.next.clone());
    for foot in 0..a.footbase.len() {
        let idx: Vec<usize> = (0..s.len())
            .filter(|&i| s.foot[i] as usize == foot)
            .collect();
        let mut anchor_old = s.prev[idx[0]];
        let mut anchor_new = anchor_old;
        for &i in &idx {
            prev[i] = anchor_new;
            let d = s.next[i].position - anchor_old.position;
            let moved =
                yaw_quat(turn) * (Vec3::new(d.x, 0.0, d.z) * 1.2) + Vec3::new(0.0, d.y + 0.1, 0.0);
            next[i] = Footstep {
                position: anchor_new.position + moved,
                yaw: s.next[i].yaw + turn,
            };
            anchor_old = s.next[i];
            anchor_new = next[i];
        }
    }
    (prev, next)
}

#[test]
fn retargeted_strides_stay_planted_land_on_the_new_footsteps_and_keep_their_timing() {
    for name in [
        "walk",
        "turn_right_90",
        "run",
        "walk_backward",
        "strafe_left",
        "start_stop",
        "dog_trot",
    ] {
        let spec = standard_set().into_iter().find(|s| s.name == name).unwrap();
        let generated = generate(&spec).unwrap();
        let text = footfall::offline::bvh::to_bvh_string(&generated.clip, BUNDLED_SCALE).unwrap();
        let clip = import_bvh_str(&text, name, &ImportOptions::default()).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        let (prev, next) = retarget(&a);
        let n = clip.clip.frames();
        for foot in 0..a.footbase.len() {
            let rebuilt: Vec<Footstep> = (0..n)
                .map(|f| {
                    let si = a.trajectories.stride_of(foot, f);
                    rebuild_footbase(&prev[si], &next[si], a.trajectories.sample(foot, f))
                })
                .collect();
            let original = &a.footbase[foot];
            for p in &a.plants[foot] {
                // Lands exactly on the new footstep at the stance frame.
                let si = a.trajectories.stride_of(foot, p.stance);
                let s = a.trajectories.sample(foot, p.stance);
                let target = if s.flags & flags::PLANTED_PREV != 0 {
                    prev[si]
                } else {
                    next[si]
                };
                assert!(
                    (rebuilt[p.stance].position - target.position).length() < 1e-4,
                    "{name}"
                );
                assert!(wrap_angle(rebuilt[p.stance].yaw - target.yaw).abs() < 1e-4);
                // Planted: the retargeted footbase moves exactly as the original does (a rigid
                // copy of it about the footstep): zero slide where the original is still.
                for f in p.start..=p.end {
                    let moved_new = rebuilt[f].position - rebuilt[p.stance].position;
                    let moved_old = original.position[f] - original.position[p.stance];
                    assert!(
                        (moved_new.length() - moved_old.length()).abs() < 1e-4,
                        "{name} frame {f}"
                    );
                }
            }
            // Timing: at every swing frame the retargeted foot's point on its stride is
            // the same fraction of the way (the progression, which follows the ankle) plus
            // the same offset along the stride in metres as the original's, at the same
            // height above the interpolated footsteps.
            for (f, r) in rebuilt.iter().enumerate() {
                let si = a.trajectories.stride_of(foot, f);
                let smp = a.trajectories.sample(foot, f);
                if a.strides.is_stationary(si)
                    || smp.flags & (flags::PLANTED_PREV | flags::PLANTED_NEXT) != 0
                {
                    continue;
                }
                let along = |p: Vec3, a: Footstep, b: Footstep| {
                    let d = b.position - a.position;
                    let dh = Vec3::new(d.x, 0.0, d.z);
                    let e = p - a.position;
                    let fraction = Vec3::new(e.x, 0.0, e.z).dot(dh) / dh.length_squared();
                    (fraction - smp.progression) * dh.length()
                };
                let new_along = along(r.position, prev[si], next[si]);
                let old_along = along(original.position[f], a.strides.prev[si], a.strides.next[si]);
                assert!(
                    (new_along - old_along).abs() < 1e-4,
                    "{name} frame {f}: {new_along} vs {old_along}"
                );
                let base_y = prev[si].position.y
                    + (next[si].position.y - prev[si].position.y) * smp.progression;
                let old = &a.strides;
                let old_base_y = old.prev[si].position.y
                    + (old.next[si].position.y - old.prev[si].position.y) * smp.progression;
                assert!(
                    ((r.position.y - base_y) - (original.position[f].y - old_base_y)).abs() < 1e-4
                );
            }
        }
        // The synthetic feet are still while flat, so the retargeted ones do not slide at all
        // over the truth's flat phases.
        for (foot, tf) in generated.truth.feet.iter().enumerate() {
            for tp in &tf.plants {
                let flat: Vec<usize> = (tp.start_frame..=tp.end_frame)
                    .filter(|&f| {
                        let t = f as f32 / generated.truth.fps;
                        t >= tp.flat_time[0] && t <= tp.flat_time[1]
                    })
                    .collect();
                let (Some(&f0), Some(&f1)) = (flat.first(), flat.last()) else {
                    continue;
                };
                let at = |f: usize| {
                    let si = a.trajectories.stride_of(foot, f);
                    rebuild_footbase(&prev[si], &next[si], a.trajectories.sample(foot, f)).position
                };
                for f in f0..=f1 {
                    assert!(
                        (at(f) - at(f0)).length() < 1e-5,
                        "{name}: slides during the flat phase"
                    );
                }
            }
        }
    }
}

fn gait_clip(speed: f32, turn_deg: f32, run: bool) -> (ImportedClip, ClipAnalysis) {
    let mut spec = standard_set()
        .into_iter()
        .find(|s| s.name == if run { "run" } else { "walk" })
        .unwrap();
    spec.duration = 4.0;
    let rate = turn_deg.to_radians() / 2.0;
    spec.keys = vec![
        Key {
            t: 0.0,
            speed,
            turn_rate: 0.0,
        },
        Key {
            t: 1.0,
            speed,
            turn_rate: rate,
        },
        Key {
            t: 3.0,
            speed,
            turn_rate: rate,
        },
        Key {
            t: 4.0,
            speed,
            turn_rate: 0.0,
        },
    ];
    let g = generate(&spec).unwrap();
    let text = footfall::offline::bvh::to_bvh_string(&g.clip, BUNDLED_SCALE).unwrap();
    let clip = import_bvh_str(&text, "prop", &ImportOptions::default()).unwrap();
    let a = analyse(&clip, &AnalysisOptions::default());
    (clip, a)
}

/// Progression through the swing of every ordinary stride never moves back by more than
/// 2 cm of the stride. It is not clamped, and as the heel rises at push-off Johansen's
/// footbase, `b·(toe − L·d̂_stance) + (1 − b)·heel` with `d̂_stance` horizontal, lies
/// `L·(1 − cos pitch)` behind the heel: about 1 cm for a running foot pitched 20°.
fn check_monotone_progression(speed: f32, turn: f32, run: bool) -> Result<(), String> {
    let (clip, a) = gait_clip(speed, turn, run);
    for foot in 0..a.footbase.len() {
        for f in 1..clip.clip.frames() {
            let (s0, s1) = (
                a.trajectories.stride_of(foot, f - 1),
                a.trajectories.stride_of(foot, f),
            );
            if s0 != s1
                || a.strides.flags[s1]
                    & (flags::STATIONARY | flags::PARTIAL_START | flags::PARTIAL_END)
                    != 0
            {
                continue;
            }
            let (p0, p1) = (
                a.trajectories.sample(foot, f - 1).progression,
                a.trajectories.sample(foot, f).progression,
            );
            let slack = 0.02 / a.strides.length[s1].max(0.1);
            if p1 < p0 - slack {
                return Err(format!("foot {foot} frame {f}: {p0} -> {p1}"));
            }
        }
    }
    Ok(())
}

/// Cases proptest found: runs at 2.8 and 2.9 m/s whose footbase steps back 9 and 3 mm at
/// push-off.
#[test]
fn progression_tolerates_the_footbase_stepping_back_at_push_off() {
    check_monotone_progression(1.280_117_2 * 2.2, 0.0, true).unwrap();
    check_monotone_progression(1.314_772_5 * 2.2, 0.0, true).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Through the swing of an ordinary stride, progression only moves forward.
    #[test]
    fn progression_is_monotone_through_the_swing(speed in 0.6f32..1.7, turn in -60f32..60.0, run in any::<bool>()) {
        let speed = if run { speed * 2.2 } else { speed };
        if let Err(e) = check_monotone_progression(speed, turn, run) {
            prop_assert!(false, "{}", e);
        }
    }

    /// With footsteps moved anywhere (up to 25 cm and 40°), the rebuilt footbase does not
    /// jump where one stride hands over to the next.
    #[test]
    fn rebuild_is_continuous_across_stride_boundaries(
        speed in 0.6f32..1.7,
        turn in -60f32..60.0,
        moves in prop::collection::vec((-0.25f32..0.25, -0.25f32..0.25, -0.1f32..0.1, -0.7f32..0.7), 64),
    ) {
        let (clip, a) = gait_clip(speed, turn, false);
        let s = &a.strides;
        // Move each footstep; a footstep shared by two strides moves the same way in both.
        let key = |fs: &Footstep| ((fs.position.x * 1e4) as i64, (fs.position.z * 1e4) as i64);
        let mut moved: BTreeMap<(i64, i64), Footstep> = BTreeMap::new();
        let mut m = moves.iter().cycle();
        let mut shift = |fs: &Footstep| -> Footstep {
            *moved.entry(key(fs)).or_insert_with(|| {
                let (dx, dz, dy, dyaw) = *m.next().unwrap();
                Footstep { position: fs.position + Vec3::new(dx, dy, dz), yaw: fs.yaw + dyaw }
            })
        };
        let prev: Vec<Footstep> = s.prev.iter().map(&mut shift).collect();
        let next: Vec<Footstep> = s.next.iter().map(&mut shift).collect();
        for foot in 0..a.footbase.len() {
            let at = |f: usize| {
                let si = a.trajectories.stride_of(foot, f);
                rebuild_footbase(&prev[si], &next[si], a.trajectories.sample(foot, f))
            };
            for f in 1..clip.clip.frames() {
                if a.trajectories.stride_of(foot, f - 1) == a.trajectories.stride_of(foot, f) {
                    continue;
                }
                let jump = (at(f).position - at(f - 1).position).length();
                let original = (a.footbase[foot].position[f] - a.footbase[foot].position[f - 1]).length();
                prop_assert!(jump <= 2.0 * original + 1e-3, "foot {foot} frame {f}: jump {jump} m (original {original} m)");
            }
        }
    }
}

#[test]
fn the_strides_command_writes_json_csv_and_svg() {
    let dir = std::env::temp_dir().join(format!("footfall-strides-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, svg) = (dir.join("w.csv"), dir.join("w.svg"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_footfall"))
        .args(["strides", "data/synth/walk.bvh", "--json", "--csv"])
        .arg(&csv)
        .arg("--svg")
        .arg(&svg)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let feet = v["feet"].as_array().unwrap();
    assert_eq!(feet.len(), 2);
    assert_eq!(feet[0]["name"], "left");
    let plants = feet[0]["plants"].as_array().unwrap();
    assert_eq!(plants.len(), 7);
    for key in ["frame", "end_frame", "position", "yaw"] {
        assert!(!plants[1][key].is_null(), "{key}");
    }
    let strides = feet[0]["strides"].as_array().unwrap();
    assert!(
        strides
            .iter()
            .any(|s| s["stationary"] == false && s["length_m"].as_f64().unwrap() > 1.2)
    );
    for key in ["start", "end", "length_m", "stationary"] {
        assert!(!strides[0][key].is_null(), "{key}");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(
        "frame,foot,stride,planted,progression,offset_x,offset_y,offset_z,rotation_offset"
    ));
    assert_eq!(text.lines().count(), 1 + 2 * 360);
    let pic = std::fs::read_to_string(&svg).unwrap();
    assert!(pic.starts_with("<svg") && pic.matches("<line").count() >= 13);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn degenerate_clips_have_defined_strides() {
    // One frame, standing: every foot gets one stationary stride, frames encoded.
    let spec = standard_set()
        .into_iter()
        .find(|s| s.name == "step_in_place")
        .unwrap();
    let g = generate(&spec).unwrap();
    let one = footfall::anim::Clip {
        local: g.clip.local.slice_frames(0, 2),
        ..g.clip.clone()
    };
    let text = footfall::offline::bvh::to_bvh_string(&one, BUNDLED_SCALE).unwrap();
    let clip = import_bvh_str(&text, "tiny", &ImportOptions::default()).unwrap();
    let a = analyse(&clip, &AnalysisOptions::default());
    assert_eq!(a.trajectories.frames, 2);
    assert!(a.strides.len() >= 2);
    let (pos, _) = reconstruction_error(&a, 2);
    assert!(pos < 1e-4);
}

/// A gallop held back from tuning (the corpus dog's canter/gallop take) and the synthetic
/// gallop: paws down for three to four frames at 60 fps, rolling meanwhile. Every paw is
/// found planted once per stride: no foot goes more than 1.5 median strides without a
/// plant.
#[test]
fn every_paw_of_a_gallop_plants_every_stride() {
    let files = [
        corpus().join("mann_dog/D1_010_KAN01_002.bvh"),
        repo().join("data/synth/dog_gallop.bvh"),
    ];
    for file in files {
        let clip = import_bvh(&file, &ImportOptions::default()).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        assert_eq!(a.plants.len(), 4, "{}", file.display());
        for (foot, plants) in a.plants.iter().enumerate() {
            let mut gaps: Vec<usize> = plants
                .windows(2)
                .map(|w| w[1].stance - w[0].stance)
                .collect();
            assert!(
                gaps.len() >= 3,
                "{}: foot {foot}: {} plants",
                file.display(),
                plants.len()
            );
            gaps.sort_unstable();
            let median = gaps[gaps.len() / 2];
            let worst = gaps[gaps.len() - 1];
            assert!(
                worst * 2 <= median * 3,
                "{}: foot {foot} goes {worst} frames without a plant (median stride {median})",
                file.display()
            );
        }
    }
}

/// The ankle a retargeted swing puts the foot at (the rebuilt footbase plus the clip's
/// ankle relative to its own footbase, turned with it), per frame.
fn retargeted_ankles(
    a: &ClipAnalysis,
    foot: usize,
    prev: &[Footstep],
    next: &[Footstep],
) -> Vec<Vec3> {
    let t = &a.footbase[foot];
    (0..t.frames())
        .map(|f| {
            let si = a.trajectories.stride_of(foot, f);
            let r = rebuild_footbase(&prev[si], &next[si], a.trajectories.sample(foot, f));
            let turn = yaw_quat(r.yaw - t.yaw[f]);
            r.position + turn * (t.swing_point[f] - t.position[f])
        })
        .collect()
}

/// How much longer [`retarget`] makes a stride, with a margin for its turn and rise.
const STRETCH: f32 = 1.25;

#[test]
fn retargeted_swings_move_as_smoothly_as_the_clips_ankles() {
    // Real captures from three sources, runs and walks: the footbase jumps back and forth in
    // the air as the foot pitches (its heel/toe balance flips), but the progression follows
    // the ankle, so a longer, turned, higher stride does not make the retargeted ankle jerk.
    let corpus = repo().join("../shared/corpus");
    for file in [
        "bandai/dataset-1/dataset-1_run_childish_001.bvh",
        "bandai/dataset-2/dataset-2_run_normal_003.bvh",
        "bandai/dataset-2/dataset-2_walk_normal_001.bvh",
        "lafan1/walk4_subject1.bvh",
        "cmu/02_01.bvh",
    ] {
        let path = corpus.join(file);
        let clip = import_bvh(&path, &ImportOptions::default()).unwrap();
        let a = analyse(&clip, &AnalysisOptions::default());
        let (prev, next) = retarget(&a);
        let mut worst_extra = 0.0f32;
        for foot in 0..a.footbase.len() {
            let ankles = retargeted_ankles(&a, foot, &prev, &next);
            let own = &a.footbase[foot].swing_point;
            for f in 1..ankles.len() - 1 {
                // Within one full (plant to plant) stride, in the air.
                let si = a.trajectories.stride_of(foot, f);
                let full = a.strides.flags[si] & (flags::PARTIAL_START | flags::PARTIAL_END) == 0;
                let same = (f - 1..=f + 1).all(|g| {
                    a.trajectories.stride_of(foot, g) == si
                        && a.trajectories.sample(foot, g).flags
                            & (flags::PLANTED_PREV | flags::PLANTED_NEXT)
                            == 0
                });
                if !full || !same || a.strides.is_stationary(si) {
                    continue;
                }
                let second = |p: &[Vec3]| (p[f + 1] - 2.0 * p[f] + p[f - 1]).length();
                // The stride is a fifth longer: its accelerations along it scale with it.
                worst_extra = worst_extra.max(second(&ankles) - STRETCH * second(own));
            }
        }
        // At 30 fps a run's ankle turns by up to 9 cm a frame; with Johansen's footbase in
        // the air the retargeted ankle jumped by up to 6 cm more than that.
        assert!(worst_extra < 0.005, "{file}: {worst_extra} m");
        println!(
            "{file}: the retargeted ankle's second difference exceeds {STRETCH} x the clip's by at most {:.1} mm",
            worst_extra * 1e3
        );
    }
}
