//! The crowd: the same inputs give the same bytes with 1 and 2 threads; a budget that counts
//! work defers requests but serves every one within the wait bound; spawning, removing and
//! re-pathing between frames; and the viewer in a headless browser.

use std::path::{Path as FsPath, PathBuf};
use std::sync::{Arc, OnceLock};

use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::runtime::ground::{Heightfield, Interpolation};
use footfall::runtime::locomotion::{Crowd, Facing, Goal, LocomotionData, Settings};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::Vec3;

mod common;
use common::{body_data, browser, chromium, element};

/// The bundled bipeds, mirrored.
fn db() -> &'static Arc<Database> {
    static DB: OnceLock<Arc<Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/synth");
        let inputs: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.extension().is_some_and(|x| x == "bvh")
                    && !p.file_stem().unwrap().to_string_lossy().starts_with("dog")
            })
            .collect();
        let config = BakeConfig {
            mirror: true,
            ..Default::default()
        };
        let (bytes, _) = bake_to_bytes(&inputs, &config, &|| {}).unwrap();
        Arc::new(Database::from_bytes(&bytes).unwrap())
    })
}

fn terrain() -> Heightfield {
    Heightfield::from_fn(
        (-30.0, -30.0),
        0.5,
        121,
        121,
        Interpolation::Bilinear,
        |x, z| 0.25 * (0.3 * x).sin() * (0.25 * z).cos(),
    )
}

/// A deterministic random path.
fn random_goal(seed: u64) -> Goal {
    let mut rng = footfall::search::sample::XorShift::from_index(seed);
    let mut r = move || rng.unit();
    let mut p = Vec3::new(r() * 30.0 - 15.0, 0.0, r() * 30.0 - 15.0);
    let mut a = r() * std::f32::consts::TAU;
    let mut points = vec![p];
    for _ in 0..5 {
        a += (r() - 0.5) * 2.0;
        p += Vec3::new(a.sin(), 0.0, a.cos()) * (2.0 + 3.0 * r());
        points.push(p);
    }
    Goal {
        path: Route::spline(&points, 0.1).unwrap(),
        facing: if r() < 0.2 {
            Facing::Target(Vec3::new(0.0, 0.0, 0.0))
        } else {
            Facing::Path
        },
        speed: 0.9 + r(),
        stop_at_end: r() < 0.7,
    }
}

fn crowd(threads: usize, n: usize, settings: Settings) -> Crowd {
    let db = db();
    let lib = LocomotionData::new(db.clone()).unwrap();
    let mut c = Crowd::new(lib, settings, threads, n).unwrap();
    for i in 0..n {
        c.spawn(random_goal(i as u64 + 1)).unwrap();
    }
    c
}

/// Every output of a frame, as bytes.
fn snapshot(c: &Crowd, out: &mut Vec<u8>) {
    for &id in c.ids() {
        out.extend(
            c.position(id)
                .unwrap()
                .to_array()
                .map(f32::to_bits)
                .iter()
                .flat_map(|b| b.to_le_bytes()),
        );
        out.extend(c.yaw(id).unwrap().to_bits().to_le_bytes());
        out.extend(c.frame(id).unwrap().to_le_bytes());
        for f in c.feet(id).unwrap() {
            for v in [f.footbase.position, f.target.position, f.next.position] {
                out.extend(v.to_array().iter().flat_map(|x| x.to_bits().to_le_bytes()));
            }
            out.push(f.planted as u8);
        }
        for j in c.joints(id).unwrap() {
            out.extend(j.to_array().iter().flat_map(|x| x.to_bits().to_le_bytes()));
        }
    }
    for e in c.events() {
        out.extend(e.character.0.to_le_bytes());
        out.extend(
            e.landed
                .to_array()
                .iter()
                .flat_map(|x| x.to_bits().to_le_bytes()),
        );
    }
}

#[test]
fn one_and_two_threads_give_the_same_bytes() {
    let ground = terrain();
    let mut outs = Vec::new();
    for threads in [1, 2] {
        let mut c = crowd(threads, 80, Settings::default());
        let mut bytes = Vec::new();
        for f in 0..400 {
            c.update(1.0 / 60.0, &ground, Budget::Unlimited);
            if f == 150 {
                // Between frames: spawn, remove, re-path.
                let id = c.ids()[3];
                c.remove(id);
                c.spawn(random_goal(999)).unwrap();
                let id = c.ids()[5];
                c.set_goal(id, random_goal(1234)).unwrap();
            }
            snapshot(&c, &mut bytes);
        }
        outs.push(bytes);
    }
    assert!(outs[0].len() > 100_000);
    assert!(outs[0] == outs[1], "1 and 2 threads differ");
}

#[test]
fn a_work_budget_defers_but_serves_everyone_within_the_bound() {
    let ground = terrain();
    let settings = Settings::default();
    let bound = settings.max_wait;
    let mut c = crowd(2, 60, settings);
    let (mut requests, mut deferred, mut overdue, mut longest) = (0, 0, 0, 0);
    // 40 blocks of 16 frames a frame: a few searches' worth for 60 characters.
    for _ in 0..600 {
        let s = c.update(1.0 / 60.0, &ground, Budget::Blocks(40));
        requests += s.requests;
        deferred += s.deferred;
        overdue += s.overdue;
        longest = longest.max(s.longest_wait);
        assert!(
            s.longest_wait <= bound,
            "waited {} > {bound}",
            s.longest_wait
        );
    }
    println!(
        "{requests} requests, {deferred} deferred, {overdue} served past the budget, longest wait {longest}"
    );
    assert!(deferred > 0, "the budget must bite");
    assert!(requests > 1000);
    // Everyone moved: no character is starved of searches.
    for i in 0..c.len() {
        assert!(
            c.path_distance(c.ids()[i]).unwrap() > 1.0 || c.arrived(c.ids()[i]).unwrap(),
            "character {i} stuck"
        );
    }
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The viewer on the demo scenario with searches recorded, both runs, opened twice by its
/// address: `#frame=N` (every character, the first in the panel) and `#char=C&search=N` (a
/// transition, its cost breakdown open). Each page's DOM (after 3 s of virtual time) says it
/// drew without errors at 1× speed, the frame asked, the canvases' checksum (they differ
/// between the two frames), the clip the panel shows (the one the recording played), the
/// search list (the character's outcomes) and the breakdown (every feature group, the
/// cost of continuing, the filter, the runners-up); the screenshots are saved as
/// `viewer.png` and `viewer-transition.png` under `target/tmp/viewer-test/`.
#[test]
fn the_viewer_draws_in_a_headless_browser() {
    use footfall::runtime::locomotion::Mode;
    use footfall::runtime::locomotion::debug::SearchOutcome;
    let Some(browser) = browser() else {
        return;
    };
    let db = db();
    let scenario = footfall::sim::Scenario::read(
        &FsPath::new(env!("CARGO_MANIFEST_DIR")).join("data/scenarios/demo_crowd.json"),
    )
    .unwrap();
    let retargeted = Settings::default();
    let baseline = Settings {
        mode: Mode::Baseline,
        ..Settings::default()
    };
    let keep = footfall::sim::Output {
        keep: true,
        debug: true,
        ..footfall::sim::Output::default()
    };
    let run =
        |s: &Settings| footfall::sim::run(db, &scenario, s, 2, &keep, Budget::Unlimited).unwrap();
    let ((rec, ground), (rec_b, _)) = (run(&retargeted), run(&baseline));
    let summary = footfall::sim::measure(&rec, &scenario, &retargeted).unwrap();
    let summary_b = footfall::sim::measure(&rec_b, &scenario, &baseline).unwrap();
    assert!(!rec.searches.is_empty() && !rec_b.searches.is_empty());
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("viewer-test");
    std::fs::create_dir_all(&out).unwrap();
    let html = out.join("viewer.html");
    let step = 2;
    footfall::sim::viewer::write_viewer(
        &html,
        "browser test",
        &[
            footfall::sim::viewer::Run {
                title: "retargeted",
                recording: &rec,
                summary: Some(&summary),
            },
            footfall::sim::viewer::Run {
                title: "baseline",
                recording: &rec_b,
                summary: Some(&summary_b),
            },
        ],
        ground.as_ref(),
        None,
        step,
    )
    .unwrap();
    let n = rec.names.len();
    let clip_name = |frame: usize, c: usize| -> &str {
        let g = rec.played[frame * n + c];
        let k = rec.clips.partition_point(|x| x.1 <= g).saturating_sub(1);
        &rec.clips[k].0
    };
    let clip_frame = |g: u32| -> String {
        let k = rec.clips.partition_point(|x| x.1 <= g).saturating_sub(1);
        format!("{}:{}", rec.clips[k].0, g - rec.clips[k].1)
    };
    // A transition after the first second, with runners-up, to open.
    let (search_frame, c, record) = rec
        .searches
        .iter()
        .find(|(f, _, r)| {
            *f >= 60 && r.outcome == SearchOutcome::Transition && !r.candidates.is_empty()
        })
        .map(|(f, c, r)| (*f, *c, r))
        .expect("a transition");
    let frame_a = if search_frame.abs_diff(120) > 10 {
        120
    } else {
        300
    };
    let url = |hash: &str| format!("file://{}{hash}", html.display());
    let pages = [
        ("viewer", format!("#frame={frame_a}")),
        (
            "viewer-transition",
            format!("#char={c}&search={search_frame}"),
        ),
    ];
    let mut checksums = Vec::new();
    for (name, hash) in &pages {
        let profile = out.join(format!("{name}-profile"));
        let dom = chromium(browser, &profile, &url(hash), "--dump-dom");
        let data = |k: &str| body_data(&dom, k);
        println!(
            "{hash}: frame {}, focus {}, clip {}, speed {}, roots in view {}, canvases {}",
            data("frame"),
            data("focus"),
            data("clip"),
            data("speed"),
            data("roots-in-view"),
            data("canvas")
        );
        assert_eq!(data("errors"), "0", "the page reported errors");
        assert_eq!(data("pixels-changed"), "true", "the canvas did not change");
        assert_eq!(data("speed"), "1", "plays at 1× by default");
        let frame: usize = data("frame").parse().unwrap();
        let focus = rec.names.iter().position(|x| *x == data("focus")).unwrap();
        // The panel shows the clip the character played at that frame.
        let panel = element(&dom, "section", "panel");
        let clip = clip_name(frame, focus);
        assert!(
            panel.contains(&format!(
                "<span class=\"clip\">{}</span>",
                html_escape(clip)
            )),
            "the panel does not show {clip}: {panel}"
        );
        assert!(panel.contains("last search") && panel.contains("next search"));
        // The character's searches are listed with their outcomes.
        let list = element(&dom, "div", "list");
        for (_, _, r) in rec.searches.iter().filter(|s| s.1 == focus) {
            let outcome = serde_json::to_value(r.outcome).unwrap();
            assert!(
                list.contains(&format!(">{}</td>", outcome.as_str().unwrap())),
                "{outcome} missing from the list"
            );
        }
        assert!(list.contains(">first</td>"));
        let detail = element(&dom, "section", "detail");
        if *name == "viewer" {
            assert_eq!(frame, frame_a);
            assert_eq!(focus, 0, "with every character, the first in the panel");
            assert_eq!(
                data("roots-in-view"),
                format!("{n}/{n}"),
                "the camera fits every character"
            );
        } else {
            // The breakdown of the transition opened: every group, chosen against playing,
            // the cost of continuing, the filter, the runners-up by clip and frame.
            assert_eq!(frame, search_frame.div_ceil(step) * step);
            assert_eq!(focus, c);
            assert!(
                list.contains("class=\"s open"),
                "the opened search is marked"
            );
            assert!(
                detail.contains(&format!("search at frame {search_frame}")),
                "{detail}"
            );
            assert!(detail.contains("transition"));
            for g in &db.schema().groups {
                assert!(
                    detail.contains(&format!("<td>{}</td>", g.name)),
                    "group {} missing: {detail}",
                    g.name
                );
            }
            assert!(detail.contains("trajectory_position"));
            assert!(detail.contains("continue cost"));
            assert!(detail.contains(&html_escape(&record.filter)));
            for &(f, _) in &record.candidates {
                assert!(detail.contains(&html_escape(&clip_frame(f))));
            }
            assert!(detail.contains(&html_escape(&clip_frame(record.chosen.unwrap()))));
        }
        checksums.push(data("canvas"));
        let shot = out.join(format!("{name}.png"));
        let _ = std::fs::remove_file(&shot);
        chromium(
            browser,
            &profile,
            &url(hash),
            &format!("--screenshot={}", shot.display()),
        );
        assert!(
            std::fs::metadata(&shot).unwrap().len() > 10_000,
            "screenshot saved"
        );
        println!("screenshot: {}", shot.display());
        let _ = std::fs::remove_dir_all(&profile);
    }
    assert_ne!(
        checksums[0], checksums[1],
        "the canvases are the same at two frames"
    );
    let shots: Vec<Vec<u8>> = pages
        .iter()
        .map(|(name, _)| std::fs::read(out.join(format!("{name}.png"))).unwrap())
        .collect();
    assert_ne!(shots[0], shots[1]);
}

#[test]
fn bounding_searches_by_the_cost_of_continuing_changes_no_output() {
    // The bound only skips frames that would not have been played: every output is the
    // same to the bit, with about half the blocks scored.
    let ground = terrain();
    let mut outs = Vec::new();
    let mut blocks = Vec::new();
    for bound_searches in [true, false] {
        let mut c = crowd(
            2,
            60,
            Settings {
                bound_searches,
                ..Settings::default()
            },
        );
        let (mut bytes, mut scored) = (Vec::new(), 0u64);
        for _ in 0..400 {
            scored += c.update(1.0 / 60.0, &ground, Budget::Unlimited).blocks;
            snapshot(&c, &mut bytes);
        }
        outs.push(bytes);
        blocks.push(scored);
    }
    println!(
        "blocks scored: bounded {} unbounded {}",
        blocks[0], blocks[1]
    );
    assert!(outs[0] == outs[1], "the bound changed an output");
    assert!(blocks[0] * 4 < blocks[1] * 3, "{blocks:?}");
}

#[test]
fn world_joints_do_not_change_the_feet() {
    // Posing only the legs (no world joint positions) gives the same feet to the bit.
    let ground = terrain();
    let mut feet = Vec::new();
    for joints in [true, false] {
        let mut c = crowd(
            2,
            60,
            Settings {
                joints,
                ..Settings::default()
            },
        );
        let mut bytes = Vec::new();
        for _ in 0..300 {
            c.update(1.0 / 60.0, &ground, Budget::Unlimited);
            for i in 0..c.len() {
                for f in c.feet(c.ids()[i]).unwrap() {
                    for v in [f.footbase.position, f.target.position] {
                        bytes.extend(v.to_array().iter().flat_map(|x| x.to_bits().to_le_bytes()));
                    }
                }
            }
        }
        assert_eq!(c.joints(c.ids()[0]).unwrap().is_empty(), !joints);
        feet.push(bytes);
    }
    assert!(
        feet[0] == feet[1],
        "the feet depend on whether joints are computed"
    );
}

#[test]
fn joints_measured_during_the_run_match_the_joints_kept() {
    // The run meters pops, bones and penetration frame by frame, so it need not keep the
    // joints; measured again from kept joints, the figures are the same.
    let db = db();
    let scenario = footfall::sim::Scenario::read(
        &FsPath::new(env!("CARGO_MANIFEST_DIR")).join("data/scenarios/demo_crowd.json"),
    )
    .unwrap();
    let settings = Settings::default();
    let keep = footfall::sim::Output {
        keep: true,
        ..footfall::sim::Output::default()
    };
    let (rec, ground) =
        footfall::sim::run(db, &scenario, &settings, 2, &keep, Budget::Unlimited).unwrap();
    let mut replayed = rec.clone();
    replayed.meters.clear();
    let (kept_none, _) = footfall::sim::run(
        db,
        &scenario,
        &settings,
        2,
        &footfall::sim::Output::default(),
        Budget::Unlimited,
    )
    .unwrap();
    assert!(
        kept_none.joints.is_empty(),
        "no joints kept unless asked for"
    );
    for c in 0..rec.names.len() {
        let online = footfall::sim::posed::measure_character(&rec, ground.as_ref(), c);
        let again = footfall::sim::posed::measure_character(&replayed, ground.as_ref(), c);
        let without = footfall::sim::posed::measure_character(&kept_none, ground.as_ref(), c);
        for m in [&again, &without] {
            assert_eq!(
                (m.pops, m.penetrating, m.foot_frames),
                (online.pops, online.penetrating, online.foot_frames)
            );
            assert_eq!(m.bone_error_max, online.bone_error_max);
            assert_eq!(m.contact, online.contact);
        }
    }
}

#[test]
fn the_pose_output_rebuilds_the_world_joints_and_keeps_the_bones() {
    use glam::Quat;
    let db = db();
    let lib = LocomotionData::new(db.clone()).unwrap();
    let max = lib.max_joints();
    let mut crowd = Crowd::new(lib, Settings::default(), 1, 2).unwrap();
    for x in [0.0f32, 3.0] {
        let path = Route::polyline(&[
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x, 0.0, 4.0),
            Vec3::new(x + 3.0, 0.0, 7.0),
        ])
        .unwrap();
        crowd
            .spawn(Goal {
                path,
                facing: Facing::Path,
                speed: 1.4,
                stop_at_end: true,
            })
            .unwrap();
    }
    let ground = footfall::runtime::ground::FlatGround { height: 0.0 };
    let (mut rot, mut pos) = (vec![Quat::IDENTITY; max], vec![Vec3::ZERO; max]);
    let (mut mrot, mut mpos) = (vec![Quat::IDENTITY; max], vec![Vec3::ZERO; max]);
    for frame in 0..240 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        if frame % 20 != 19 {
            continue;
        }
        for i in 0..crowd.len() {
            let n = crowd
                .local_pose(crowd.ids()[i], &mut rot, &mut pos)
                .unwrap();
            assert_eq!(
                crowd
                    .model_pose(crowd.ids()[i], &mut mrot, &mut mpos)
                    .unwrap(),
                n
            );
            let skel = &db.schema().skeletons[crowd.skeleton(crowd.ids()[i]).unwrap()];
            // Forward kinematics of the local pose from the character's transform gives
            // back the world joints, and the model pose is them in character space.
            let root = (
                Quat::from_rotation_y(crowd.yaw(crowd.ids()[i]).unwrap()),
                crowd.position(crowd.ids()[i]).unwrap(),
            );
            let (mut world_rot, mut world) = (vec![Quat::IDENTITY; n], vec![Vec3::ZERO; n]);
            for j in 0..n {
                let (pr, pp) = match skel.joints[j].parent {
                    Some(q) => (world_rot[q], world[q]),
                    None => root,
                };
                world_rot[j] = pr * rot[j];
                world[j] = pp + pr * pos[j];
                assert!(
                    (world[j] - crowd.joints(crowd.ids()[i]).unwrap()[j]).length() < 1e-4,
                    "joint {j}"
                );
                let want = crowd.joint_rotations(crowd.ids()[i]).unwrap()[j];
                // (Compared component-wise, up to sign: `angle_between` goes through an
                // arccosine, whose slope near 1 turns float rounding into milliradians.)
                let (got, want_unit) = (world_rot[j], want.normalize());
                assert!(
                    (got - want_unit).length().min((got + want_unit).length()) < 1e-4,
                    "joint {j} frame {frame}: {got} vs {want}"
                );
                assert!(
                    (want.length() - 1.0).abs() < 1e-3,
                    "joint {j}: rotation not unit"
                );
                let m = root.0 * mpos[j] + root.1;
                assert!((m - crowd.joints(crowd.ids()[i]).unwrap()[j]).length() < 1e-4);
                // Bones keep their rest lengths: what a skinned mesh needs.
                if skel.joints[j].parent.is_some() && !skel.joints[j].translated {
                    let rest = Vec3::from_array(skel.joints[j].offset).length();
                    assert!((pos[j].length() - rest).abs() < 1e-3, "joint {j}");
                }
            }
        }
    }
    // A bad index or short buffers are errors, not panics.
    assert!(
        crowd
            .local_pose(crowd.ids()[0], &mut rot[..2], &mut pos[..2])
            .is_err()
    );
    // A removed character's id is an answer (None, an error), not a panic.
    let gone = crowd.ids()[1];
    assert!(crowd.remove(gone));
    assert!(crowd.local_pose(gone, &mut rot, &mut pos).is_err());
    assert!(crowd.position(gone).is_none() && crowd.feet(gone).is_none());
    assert!(crowd.local_pose(crowd.ids()[0], &mut rot, &mut pos).is_ok());
}

#[test]
fn a_stick_steers_a_character_without_forcing_searches() {
    use footfall::runtime::locomotion::Stick;
    let db = db();
    let lib = LocomotionData::new(db.clone()).unwrap();
    let mut crowd = Crowd::new(lib, Settings::default(), 1, 1).unwrap();
    let id = crowd
        .spawn(Goal {
            path: Route::polyline(&[Vec3::ZERO]).unwrap(),
            facing: Facing::Path,
            speed: 0.0,
            stop_at_end: false,
        })
        .unwrap();
    let ground = footfall::runtime::ground::FlatGround { height: 0.0 };
    let dt = 1.0 / 60.0;
    let (mut forced, mut footsteps) = (0, 0);
    let at = |crowd: &Crowd| crowd.position(id).unwrap();
    let mut marks = Vec::new();
    // Forward for 3 s, to the side for 3 s (facing forward: a strafe), then let go.
    for frame in 0..480 {
        let stick = match frame {
            0..180 => Stick {
                velocity: Vec3::new(0.0, 0.0, 1.3),
                facing: None,
            },
            180..360 => Stick {
                velocity: Vec3::new(-1.0, 0.0, 0.0),
                facing: Some(0.0),
            },
            _ => Stick::default(),
        };
        crowd.steer(id, stick, dt).unwrap();
        let stats = crowd.update(dt, &ground, Budget::Unlimited);
        forced += stats.forced;
        footsteps += crowd.events().len();
        if frame % 60 == 59 {
            marks.push(at(&crowd));
        }
        let p = at(&crowd);
        assert!(p.is_finite() && crowd.yaw(id).unwrap().is_finite());
        for f in crowd.feet(id).unwrap() {
            assert!(f.footbase.position.is_finite());
        }
    }
    let (after_forward, after_side, end) = (marks[2], marks[5], marks[7]);
    assert!(
        after_forward.z > 2.5 && after_forward.x.abs() < 0.5,
        "{after_forward}"
    );
    assert!(
        after_side.x < after_forward.x - 2.0,
        "{after_forward} -> {after_side}"
    );
    assert!(
        (after_side.z - after_forward.z).abs() < 1.0,
        "{after_forward} -> {after_side}"
    );
    // Facing kept forward while it strafed; standing still once let go.
    assert!((end - marks[6]).length() < 0.3, "{} -> {end}", marks[6]);
    assert!(footsteps >= 8, "{footsteps} footsteps");
    // Steering re-paths every frame but forces no search (the first frame's only).
    assert!(forced <= 2, "{forced} forced searches");
    // A stale id or a stick that is not finite is an error.
    assert!(
        crowd
            .steer(
                id,
                Stick {
                    velocity: Vec3::NAN,
                    facing: None
                },
                dt
            )
            .is_err()
    );
    crowd.remove(id);
    assert!(crowd.steer(id, Stick::default(), dt).is_err());
}

#[test]
fn crowds_own_or_share_their_database_and_move_between_threads() {
    fn sendable<T: Send + 'static>() {}
    sendable::<Crowd>();
    sendable::<LocomotionData>();
    let db = db();
    let ground = footfall::runtime::ground::FlatGround { height: 0.0 };
    // Two crowds share one database, each on its own thread, with no borrow to outlive:
    // the same goal gives the same motion on both.
    let run = |db: Arc<Database>| {
        std::thread::spawn(move || {
            let mut crowd =
                Crowd::new(LocomotionData::new(db).unwrap(), Settings::default(), 1, 1).unwrap();
            let id = crowd.spawn(random_goal(7)).unwrap();
            for _ in 0..120 {
                crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
            }
            crowd.position(id).unwrap()
        })
    };
    let (a, b) = (run(db.clone()), run(db.clone()));
    let (a, b) = (a.join().unwrap(), b.join().unwrap());
    assert_eq!(a, b);
    assert!(a.is_finite());
    // A crowd can own its database outright (no Arc at the call site), and a dropped crowd
    // lets go of a shared one.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/synth");
    let (bytes, _) =
        bake_to_bytes(&[dir.join("walk.bvh")], &BakeConfig::default(), &|| {}).unwrap();
    let small = Database::from_bytes(&bytes).unwrap();
    let owned = LocomotionData::new(small).unwrap();
    assert!(Crowd::new(owned, Settings::default(), 1, 1).is_ok());
    let shared = Arc::new(Database::from_bytes(&bytes).unwrap());
    let crowd = Crowd::new(
        LocomotionData::new(shared.clone()).unwrap(),
        Settings::default(),
        1,
        1,
    )
    .unwrap();
    assert_eq!(Arc::strong_count(&shared), 2);
    assert!(Arc::ptr_eq(crowd.data().database(), &shared));
    // Crowds can share the validated data itself.
    let data = crowd.data().clone();
    let second = Crowd::new(data, Settings::default(), 1, 1).unwrap();
    assert!(Arc::ptr_eq(crowd.data(), second.data()));
    drop((crowd, second));
    assert_eq!(Arc::strong_count(&shared), 1);
}

#[test]
fn debug_records_say_what_each_search_chose_and_why_and_agree_with_a_reference_scan() {
    use footfall::runtime::locomotion::debug::SearchOutcome;
    let db = db();
    let ground = footfall::runtime::ground::FlatGround { height: 0.0 };
    let settings = Settings {
        debug: true,
        ..Settings::default()
    };
    let tc = settings.transition_cost;
    let mut crowd = Crowd::new(LocomotionData::new(db.clone()).unwrap(), settings, 1, 8).unwrap();
    for i in 0..8 {
        crowd.spawn(random_goal(100 + i)).unwrap();
    }
    let (mut records, mut outcomes) = (0, std::collections::BTreeMap::new());
    for _ in 0..600 {
        let stats = crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        let log = crowd.searches();
        assert_eq!(log.len(), stats.requests, "one record per request");
        let transitions = log
            .iter()
            .filter(|r| r.outcome == SearchOutcome::Transition)
            .count();
        assert_eq!(transitions, stats.transitions);
        for r in log {
            records += 1;
            *outcomes.entry(format!("{:?}", r.outcome)).or_insert(0) += 1;
            assert!(r.exact, "unlimited searches run to the end");
            let best = r.candidates.first().map(|c| c.1);
            for w in r.candidates.windows(2) {
                assert!(w[0].1 <= w[1].1, "runners-up cheapest first");
            }
            let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * (1.0 + a.abs());
            match r.chosen {
                Some(frame) => {
                    // The groups add up to the search's cost, and the reference scan finds
                    // nothing cheaper: the pruned search was exact.
                    let sum: f32 = r.groups.iter().map(|g| g.chosen).sum();
                    let extra = if frame == r.playing { 0.0 } else { tc };
                    assert!(
                        close(sum + extra, r.cost),
                        "{} + {extra} vs {}",
                        sum,
                        r.cost
                    );
                    assert!(close(best.unwrap(), r.cost), "{best:?} vs {}", r.cost);
                    if r.outcome == SearchOutcome::Transition {
                        assert!(r.cost < r.continue_cost);
                    }
                }
                None => {
                    if r.outcome == SearchOutcome::NothingCheaper {
                        assert!(best.is_none_or(|b| b >= r.continue_cost * (1.0 - 1e-4)));
                    }
                }
            }
            assert!(!r.filter.is_empty());
            // The desired and the matched trajectories, one point per sample distance.
            let samples = db.schema().distances.len();
            assert_eq!(r.desired.len(), samples);
            assert_eq!(
                r.matched.len(),
                if r.chosen.is_some() { samples } else { 0 }
            );
            assert!(r.desired.iter().flatten().all(|v| v.is_finite()));
            assert_eq!(r.query.len(), db.dims());
        }
    }
    println!("{records} searches: {outcomes:?}");
    assert!(records > 100, "{records}");
    assert!(outcomes.contains_key("Transition") && outcomes.contains_key("First"));
    // Without `debug`, nothing is recorded.
    let mut quiet = Crowd::new(
        LocomotionData::new(db.clone()).unwrap(),
        Settings::default(),
        1,
        1,
    )
    .unwrap();
    quiet.spawn(random_goal(1)).unwrap();
    quiet.update(1.0 / 60.0, &ground, Budget::Unlimited);
    assert!(quiet.searches().is_empty());
}
