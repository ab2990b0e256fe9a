//! The bundled synthetic set: it is exactly what `footfall synth` writes, and its feet are
//! genuinely planted during every ground-truth stance after a round trip through BVH.

use std::path::{Path, PathBuf};

use footfall::anim::LegKind;
use footfall::offline::bvh::to_bvh_string;
use footfall::offline::import::UnitSource;
use footfall::offline::synth::truth::{check_stance, read_truth};
use footfall::offline::synth::{self, BUNDLED_SCALE, BodyKind, generate, standard_set};
use footfall::offline::units::Unit;
use footfall::offline::{ImportOptions, import_bvh};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/synth")
}

#[test]
fn bundled_data_is_what_synth_generates() {
    for spec in standard_set() {
        let a = generate(&spec).unwrap();
        let b = generate(&spec).unwrap();
        let text = to_bvh_string(&a.clip, BUNDLED_SCALE).unwrap();
        assert_eq!(
            text,
            to_bvh_string(&b.clip, BUNDLED_SCALE).unwrap(),
            "{}: not deterministic",
            spec.name
        );
        let bundled = std::fs::read_to_string(data_dir().join(format!("{}.bvh", spec.name)))
            .unwrap_or_else(|e| {
                panic!(
                    "{}: {e}; run `footfall synth --out-dir data/synth`",
                    spec.name
                )
            });
        assert!(
            text == bundled,
            "{}: data/synth is stale; run `footfall synth --out-dir data/synth`",
            spec.name
        );
        let truth = read_truth(&data_dir().join(format!("{}.footsteps.json", spec.name))).unwrap();
        assert_eq!(truth, a.truth, "{}: truth file is stale", spec.name);
    }
}

#[test]
fn ground_truth_plants_are_stationary_after_import() {
    let mut checked = 0;
    for spec in standard_set() {
        let path = data_dir().join(format!("{}.bvh", spec.name));
        let clip = import_bvh(&path, &ImportOptions::default()).unwrap();
        assert_eq!(
            clip.unit_source,
            UnitSource::Guessed {
                unit: Unit::Centimetres
            },
            "{}",
            spec.name
        );
        let truth = read_truth(&path.with_extension("footsteps.json")).unwrap();
        let check = check_stance(&clip, &truth).unwrap();
        assert!(check.frames_checked > 0, "{}", spec.name);
        assert!(
            check.max_slide < 1e-4,
            "{}: a planted pivot slides {:.4} mm",
            spec.name,
            check.max_slide * 1e3
        );
        assert!(
            check.max_position_error < 1e-4,
            "{}: flat foot is {:.4} mm from its truth position",
            spec.name,
            check.max_position_error * 1e3
        );
        checked += check.frames_checked;
    }
    assert!(checked > 5000, "only {checked} stance frames checked");
}

#[test]
fn rig_detection_names_the_synthetic_legs() {
    for spec in standard_set() {
        let path = data_dir().join(format!("{}.bvh", spec.name));
        let clip = import_bvh(&path, &ImportOptions::default()).unwrap();
        let names: Vec<&str> = clip.rig.legs.iter().map(|l| l.name.as_str()).collect();
        match spec.body {
            BodyKind::Biped => {
                assert_eq!(names, ["left", "right"]);
                for l in &clip.rig.legs {
                    assert!(
                        (l.foot_length - 0.19).abs() < 1e-3,
                        "foot length {}",
                        l.foot_length
                    );
                }
            }
            BodyKind::Quadruped => {
                assert_eq!(
                    names,
                    ["front_left", "front_right", "hind_left", "hind_right"]
                );
                assert!(clip.rig.legs[..2].iter().all(|l| l.kind == LegKind::Front));
            }
        }
    }
}

fn truth_of(name: &str) -> synth::Truth {
    generate(standard_set().iter().find(|s| s.name == name).unwrap())
        .unwrap()
        .truth
}

#[test]
fn the_set_covers_its_locomotion_cases() {
    // Plants of a foot never overlap and come in time order.
    for spec in standard_set() {
        let t = generate(&spec).unwrap().truth;
        for foot in &t.feet {
            assert!(!foot.plants.is_empty(), "{} {}", spec.name, foot.name);
            for w in foot.plants.windows(2) {
                assert!(
                    w[0].off_time < w[1].strike_time,
                    "{} {}",
                    spec.name,
                    foot.name
                );
                assert!(w[0].end_frame < w[1].start_frame);
            }
        }
    }
    // Marching in place: consecutive plants of a foot at the same spot (stationary strides).
    let march = truth_of("step_in_place");
    for foot in &march.feet {
        assert!(foot.plants.len() >= 3);
        for w in foot.plants.windows(2) {
            let d = glam::Vec3::from(w[1].position) - glam::Vec3::from(w[0].position);
            assert!(d.length() < 1e-6);
        }
    }
    // Turning on the spot: the feet turn by about 90 degrees while staying near the root.
    let spot = truth_of("turn_on_spot_90");
    for foot in &spot.feet {
        let yaw_change = foot.plants.last().unwrap().yaw - foot.plants[0].yaw;
        assert!(
            (yaw_change - std::f32::consts::FRAC_PI_2).abs() < 0.05,
            "{yaw_change}"
        );
        assert!(
            foot.plants
                .iter()
                .all(|p| glam::Vec3::from(p.position).length() < 0.2)
        );
    }
    // Running has flight phases: moments when no foot is on the ground.
    let run = truth_of("run");
    let in_stance = |t: f32| {
        run.feet.iter().any(|f| {
            f.plants
                .iter()
                .any(|p| p.strike_time <= t && t <= p.off_time)
        })
    };
    let flight = (0..run.frames)
        .filter(|&f| !in_stance(f as f32 / run.fps))
        .count();
    assert!(flight > run.frames / 10, "only {flight} flight frames");
    // Walking has double support instead.
    let walk = truth_of("walk");
    let both = (0..walk.frames)
        .filter(|&f| {
            let t = f as f32 / walk.fps;
            walk.feet.iter().all(|ft| {
                ft.plants
                    .iter()
                    .any(|p| p.strike_time <= t && t <= p.off_time)
            })
        })
        .count();
    assert!(both > walk.frames / 10);
    // Backwards walking: the feet travel opposite to the heading.
    let back = truth_of("walk_backward");
    let p = &back.feet[0].plants;
    assert!(p.last().unwrap().position[2] < p[0].position[2] - 2.0);
    assert!(p.iter().all(|x| x.yaw.abs() < 1e-3));
    // Strafing left: feet travel toward +X while facing +Z.
    let strafe = truth_of("strafe_left");
    let p = &strafe.feet[0].plants;
    assert!(p.last().unwrap().position[0] > p[0].position[0] + 2.0);
    assert!(p.iter().all(|x| x.yaw.abs() < 1e-3));
}

#[test]
fn extracted_root_motion_follows_the_driving_path() {
    for name in [
        "walk",
        "turn_right_90",
        "turn_left_180",
        "walk_backward",
        "strafe_left",
        "run",
        "dog_walk",
    ] {
        let spec = standard_set().into_iter().find(|s| s.name == name).unwrap();
        let generated = generate(&spec).unwrap();
        let text = to_bvh_string(&generated.clip, BUNDLED_SCALE).unwrap();
        let imported =
            footfall::offline::import::import_bvh_str(&text, name, &ImportOptions::default())
                .unwrap();
        let rm = &imported.root_motion;
        // Skip the ends, where the centred smoothing window is one-sided.
        let n = rm.frames();
        let range = n / 10..n - n / 10;
        // The extracted root in the driving path's character frame: a constant offset (zero
        // for the biped's pelvis; the middle of the legs, ahead of the dog's hips).
        let offsets: Vec<glam::Vec3> = range
            .clone()
            .map(|f| {
                let (p, yaw) = generated.root_truth[f];
                footfall::anim::rotation::yaw_quat(yaw).inverse() * (rm.position[f] - p)
            })
            .collect();
        let mean = offsets.iter().copied().sum::<glam::Vec3>() / offsets.len() as f32;
        let expected_offset = if spec.body == BodyKind::Quadruped {
            0.15
        } else {
            0.0
        };
        assert!(
            (mean - glam::Vec3::Z * expected_offset).length() < 0.01,
            "{name}: mean offset {mean:?}"
        );
        // The simulation bone follows the pelvis, which sways 2 cm over the stride.
        let worst_pos = offsets
            .iter()
            .map(|o| (*o - mean).length())
            .fold(0.0, f32::max);
        let worst_yaw = range
            .map(|f| {
                footfall::anim::rotation::wrap_angle(rm.yaw[f] - generated.root_truth[f].1).abs()
            })
            .fold(0.0, f32::max);
        assert!(
            worst_pos < 0.03,
            "{name}: root wanders {worst_pos:.3} m around the driving path"
        );
        assert!(
            worst_yaw < 5f32.to_radians(),
            "{name}: heading off by {:.1} deg",
            worst_yaw.to_degrees()
        );
        // In character space the pelvis sits above the root, facing forward.
        let cs = rm.character_space(&imported.model);
        let hips = cs.translation(0, n / 2) + glam::Vec3::Z * expected_offset;
        assert!(
            hips.x.abs() < 0.05 && hips.z.abs() < 0.05,
            "{name}: hips at {hips:?} in character space"
        );
    }
}
