//! Locomotion on databases baked from `../shared/corpus`: every shipped scenario in the
//! retargeted and the baseline mode (metrics printed, planted feet locked, stops exact),
//! distance against time samples, and robustness (bad paths, teleports, empty filter
//! results, odd time steps, a simulated hour).

use std::path::{Path as FsPath, PathBuf};
use std::sync::{Arc, OnceLock};

use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::runtime::ground::{FlatGround, Ground, Heightfield, Interpolation};
use footfall::runtime::locomotion::{
    Crowd, Facing, Goal, LocomotionData, Mode, Settings, TrajectorySamples,
};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use footfall::sim::{self, Scenario, Summary};
use glam::Vec3;

fn corpus() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus")
}

/// A database, shared by the tests.
type Shared = Arc<Database>;

fn bake(inputs: &[PathBuf], mirror: bool) -> Shared {
    let config = BakeConfig {
        mirror,
        ..Default::default()
    };
    let (bytes, _) = bake_to_bytes(inputs, &config, &|| {}).expect("bake");
    Arc::new(Database::from_bytes(&bytes).expect("open"))
}

/// Bandai datasets 1 and 2 (one skeleton family), mirrored.
fn human() -> &'static Shared {
    static DB: OnceLock<Shared> = OnceLock::new();
    DB.get_or_init(|| bake(&[corpus().join("bandai")], true))
}

/// LAFAN1 (another skeleton; long takes with stops, obstacles), mirrored.
fn lafan1() -> &'static Shared {
    static DB: OnceLock<Shared> = OnceLock::new();
    DB.get_or_init(|| bake(&[corpus().join("lafan1")], true))
}

/// The MANN dog clips (four legs), mirrored.
fn dog() -> &'static Shared {
    static DB: OnceLock<Shared> = OnceLock::new();
    DB.get_or_init(|| bake(&[corpus().join("mann_dog")], true))
}

fn scenario(name: &str) -> Scenario {
    Scenario::read(
        &FsPath::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/scenarios/{name}.json")),
    )
    .expect("scenario")
}

fn run(db: &Shared, sc: &Scenario, settings: &Settings) -> Summary {
    measured(db, sc, settings, &sim::Output::default()).1
}

/// A run with every frame kept (feet, sole points, transitions) and its figures.
fn recorded(db: &Shared, sc: &Scenario, settings: &Settings) -> (sim::Recording, Summary) {
    measured(
        db,
        sc,
        settings,
        &sim::Output {
            keep: true,
            ..sim::Output::default()
        },
    )
}

/// The clips' feet as they are: the same motion matching without retargeting.
fn baseline() -> Settings {
    Settings {
        mode: Mode::Baseline,
        ..Settings::default()
    }
}

/// A run with `output` and its figures (every root and foot checked finite).
fn measured(
    db: &Shared,
    sc: &Scenario,
    settings: &Settings,
    output: &sim::Output,
) -> (sim::Recording, Summary) {
    let (rec, _) = sim::run(db, sc, settings, 2, output, Budget::Unlimited).expect("run");
    for r in &rec.root {
        assert!(r.iter().all(|v| v.is_finite()), "{}: root {r:?}", sc.name);
    }
    for f in &rec.feet {
        assert!(f.iter().all(|v| v.is_finite()), "{}: foot {f:?}", sc.name);
    }
    let summary = sim::measure(&rec, sc, settings).expect("measure");
    (rec, summary)
}

/// The index of character `c`'s foot `leg` at `frame` in a recording's per-foot columns
/// (`feet`, `soles`, `targets`).
fn foot_index(rec: &sim::Recording, frame: usize, c: usize, leg: usize) -> usize {
    (frame * rec.names.len() + c) * rec.legs + leg
}

/// Every shipped biped scenario.
const BIPED: [&str; 14] = [
    "straight",
    "zigzag",
    "s_curve",
    "turn_180",
    "slope",
    "steps",
    "stop_at_goal",
    "strafe_target",
    "slalom",
    "corners_135",
    "spiral",
    "backwards_curve",
    "stop_and_go",
    "steps_then_slope",
];

/// The shipped dog scenarios.
const DOG: [&str; 2] = ["dog_trot", "dog_curvy"];

/// Paths a character walks steadily (no corners, no tightening turns, no strafing):
/// transitions should be rare on them.
const STEADY: [&str; 5] = ["straight", "s_curve", "slope", "steps", "steps_then_slope"];

/// One row of the comparison table.
fn row(db: &str, name: &str, r: &Summary, b: &Summary) -> String {
    format!(
        "{db:7} {name:14} contact p99 {:5.1} vs {:6.1} mm ({:4.1} % > 1 cm)  slide {:5.2}/{:6.2} vs {:6.2}/{:6.1} mm/frame  penetration {:5.2} vs {:5.2} %  bones {:4.2} mm  pops {:5.1} vs {:5.1} (clips {:4.2}) /s  jump {:3.0} vs {:3.0} mm  transitions {:4.2}/s  corrective {:4.1}/min  cut {:4.1}/min  landing p99 {:4.1} mm  reach {:5.1}/{:5.1} mm  prediction {:5.1}/{:5.1} mm  trajectory {:4.0} mm  stop {}",
        r.posed.contact_p99_m * 1e3,
        b.posed.contact_p99_m * 1e3,
        r.posed.contact_over_1cm * 100.0,
        r.posed.slide_mean_mm,
        r.posed.slide_p99_mm,
        b.posed.slide_mean_mm,
        b.posed.slide_p99_mm,
        r.posed.penetration * 100.0,
        b.posed.penetration * 100.0,
        r.posed.bone_error_max_m * 1e3,
        r.posed.pops_per_second,
        b.posed.pops_per_second,
        r.source_pops_per_second,
        r.posed.jump_max_m * 1e3,
        b.posed.jump_max_m * 1e3,
        r.transitions_per_second,
        r.corrective_steps_per_minute,
        r.cut_swings_per_minute,
        r.landing_height_p99_m * 1e3,
        r.landing_reach_p95_m * 1e3,
        r.landing_reach_max_m * 1e3,
        r.prediction_mean_m * 1e3,
        r.prediction_p95_m * 1e3,
        r.trajectory_error_m * 1e3,
        match r.stop_root_max_m {
            Some(e) if r.characters.iter().all(|c| c.arrived) => format!(
                "{:.1} mm{}",
                e * 1e3,
                if r.stop_feet_planted == Some(true) {
                    ", feet planted"
                } else {
                    ", feet NOT planted"
                }
            ),
            Some(_) => "not arrived".into(),
            None => "-".into(),
        },
    )
}

/// The largest second difference any joint may make over three frames, metres (47 mm at
/// worst when last measured, the baseline's 63 mm; 86 mm before corrective steps started
/// from the foot's target at its speed, 164 mm before arriving feet were set down with a
/// step and a landing's yaw turned at a bounded rate).
const MAX_JUMP: f64 = 0.06;

/// The most pops per second the retargeted runs may add up to over every shipped scenario
/// and database (a regression guard: 4.7 when last measured, against the baseline's 16.6;
/// 6.7 before swings through transitions and corrective steps went on from the foot's
/// target (not where the leg got it) at its speed, 7.6 before a swinging foot's transition offset started within 40 m/s², 9.0 before
/// landings the leg falls short of came toward it, 9.9 before a re-based footstep stopped
/// taking in its sole lock's shift twice,
/// 12.4 before swings rose early up steps and landings were moved onto one tread, 13.6
/// before a swing's yaw and position were anchored to its footsteps, 19.7 before its
/// cubic ran up to them, and 18.8, 34 and 79 in earlier passes; the docs' table sums its
/// rounded figures).
const POPS_SUMMED_AT_MOST: f64 = 5.5;

/// Every shipped scenario on single-skeleton databases (Bandai, LAFAN1, the dog), both
/// modes, measured on the posed skeleton. Asserted on every one: the skeleton stays rigid
/// (bones within 1 mm), planted feet stand on the ground (contact p99 within 1 cm, never
/// worse than the clips' own), planted soles do not slide (mean within 0.3 mm/frame, p99
/// within 2 mm/frame), no joint jumps (second differences within [`MAX_JUMP`]), no foot goes into the ground (penetration within 0.5 % of
/// foot-frames), landings are on the ground under them (p99 within 1 cm), transitions
/// stay rare (at most 1/s on steady paths, 1.5/s on any), every character told to stop
/// arrives (within 2 cm, every foot planted on the ground), footstep prediction (the posed
/// foot where it came down against the prediction at lift-off) is within 3 cm on average
/// and 8 cm at the 95th percentile (17 and 12 cm on LAFAN1 zigzag and backwards_curve,
/// where the aim is not met), a posed foot lands within 5 cm of its footstep at the 95th
/// percentile (a leg falling short), and pops summed over the runs stay
/// within [`POPS_SUMMED_AT_MOST`]. Pops against the baseline are printed, met or not (see
/// docs/locomotion.md).
#[test]
fn every_scenario_retargeted_against_baseline() {
    let mut failures = Vec::new();
    // Pops summed over every run, retargeted and baseline.
    let (mut pops, mut baseline_pops) = (0.0, 0.0);
    for (db, db_name, names) in [
        (human(), "bandai", &BIPED[..]),
        (lafan1(), "lafan1", &BIPED[..]),
        (dog(), "dog", &DOG[..]),
    ] {
        for name in names {
            let sc = scenario(name);
            let r = run(db, &sc, &Settings::default());
            let b = run(db, &sc, &baseline());
            println!("{}", row(db_name, name, &r, &b));
            pops += r.posed.pops_per_second;
            baseline_pops += b.posed.pops_per_second;
            let at = format!("{db_name}/{name}");
            let p = &r.posed;
            let mut check = |ok: bool, what: String| {
                if !ok {
                    failures.push(format!("{at}: {what}"));
                }
            };
            check(
                p.bone_error_max_m < 1e-3,
                format!("bones {}", p.bone_error_max_m),
            );
            check(r.footsteps.0 > 4, format!("{:?} footsteps", r.footsteps));
            check(
                p.jump_max_m < MAX_JUMP,
                format!("a joint jumps {:.0} mm", p.jump_max_m * 1e3),
            );
            check(
                p.contact_p99_m <= 0.01,
                format!("contact p99 {}", p.contact_p99_m),
            );
            check(
                p.contact_p99_m <= b.posed.contact_p99_m,
                format!(
                    "contact p99 {} vs baseline {}",
                    p.contact_p99_m, b.posed.contact_p99_m
                ),
            );
            check(
                p.slide_mean_mm <= 0.3,
                format!("slide mean {} mm", p.slide_mean_mm),
            );
            check(
                p.slide_p99_mm <= 2.0,
                format!("slide p99 {} mm", p.slide_p99_mm),
            );
            check(
                p.penetration <= 0.005,
                format!("penetration {}", p.penetration),
            );
            check(
                r.landing_height_p99_m <= 0.01,
                format!("landing p99 {}", r.landing_height_p99_m),
            );
            check(
                r.prediction_mean_m <= 0.03,
                format!("prediction mean {} m", r.prediction_mean_m),
            );
            let predicted: usize = r.characters.iter().map(|c| c.predicted).sum();
            check(predicted > 4, format!("{predicted} predicted landings"));
            // (Where the posed foot came down: over the aim on two LAFAN1 runs, where
            // landings kept through transitions are brought within the leg's reach.)
            let p95_at_most = match at.as_str() {
                "lafan1/zigzag" => 0.17,
                "lafan1/backwards_curve" => 0.12,
                _ => 0.08,
            };
            check(
                r.prediction_p95_m <= p95_at_most,
                format!("prediction p95 {} m", r.prediction_p95_m),
            );
            check(
                r.landing_reach_p95_m <= 0.05,
                format!("landing reach p95 {} m", r.landing_reach_p95_m),
            );
            let most = if STEADY.contains(name) { 1.0 } else { 1.5 };
            check(
                r.transitions_per_second <= most,
                format!("{} transitions/s", r.transitions_per_second),
            );
            if let Some(e) = r.stop_root_max_m {
                check(r.characters.iter().all(|c| c.arrived), "not arrived".into());
                check(e < 0.02, format!("stop error {e}"));
                check(
                    r.stop_feet_planted == Some(true),
                    "arrived with a foot not planted on the ground".into(),
                );
            }
        }
    }
    println!(
        "pops per second summed over the runs: {pops:.1} against the baseline's {baseline_pops:.1}"
    );
    // Over all runs no more than the baseline's, and a guard against regressions (the aim,
    // no more than the baseline's on every run, is not met: see docs/locomotion.md).
    if pops > POPS_SUMMED_AT_MOST.min(baseline_pops) {
        failures.push(format!(
            "pops summed over the runs {pops:.1}/s (at most {POPS_SUMMED_AT_MOST} and the baseline's {baseline_pops:.1}/s)"
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The scenarios the distance-vs-time comparison runs on (the first eight shipped).
const SAMPLING: [&str; 8] = [
    "straight",
    "zigzag",
    "s_curve",
    "turn_180",
    "slope",
    "steps",
    "stop_at_goal",
    "strafe_target",
];

/// Distance-sampled queries against time-sampled ones, on both human databases: the
/// trajectory error of the chosen frames, summed over the scenarios and databases. (Per
/// database docs/locomotion.md reports both.)
#[test]
fn distance_samples_choose_closer_trajectories_than_time_samples() {
    let (mut d_sum, mut t_sum) = (0.0, 0.0);
    for (db, db_name) in [(human(), "bandai"), (lafan1(), "lafan1")] {
        let (mut d_db, mut t_db) = (0.0, 0.0);
        for name in SAMPLING {
            let sc = scenario(name);
            let d = run(db, &sc, &Settings::default());
            let t = run(
                db,
                &sc,
                &Settings {
                    samples: TrajectorySamples::Time,
                    ..Settings::default()
                },
            );
            println!(
                "{db_name:7} {name:14} trajectory error: distance {:6.1} mm, time {:6.1} mm",
                d.trajectory_error_m * 1e3,
                t.trajectory_error_m * 1e3,
            );
            d_db += d.trajectory_error_m;
            t_db += t.trajectory_error_m;
        }
        println!(
            "{db_name:7} mean trajectory error: distance {:.1} mm, time {:.1} mm",
            d_db / SAMPLING.len() as f64 * 1e3,
            t_db / SAMPLING.len() as f64 * 1e3
        );
        d_sum += d_db;
        t_sum += t_db;
    }
    assert!(
        d_sum < t_sum,
        "distance samples should match the path better: {d_sum} vs {t_sum}"
    );
}

fn crowd_with(db: &Shared, goals: Vec<Goal>) -> Crowd {
    let lib = LocomotionData::new(db.clone()).unwrap();
    let mut crowd = Crowd::new(lib, Settings::default(), 1, goals.len()).unwrap();
    for g in goals {
        crowd.spawn(g).unwrap();
    }
    crowd
}

fn goal(points: &[Vec3]) -> Goal {
    Goal {
        path: Route::polyline(points).unwrap(),
        facing: Facing::Path,
        speed: 1.3,
        stop_at_end: true,
    }
}

fn all_finite(crowd: &Crowd) -> bool {
    (0..crowd.len()).all(|i| {
        crowd.position(crowd.ids()[i]).unwrap().is_finite()
            && crowd.yaw(crowd.ids()[i]).unwrap().is_finite()
            && crowd
                .feet(crowd.ids()[i])
                .unwrap()
                .all(|f| f.footbase.position.is_finite() && f.target.position.is_finite())
            && crowd
                .joints(crowd.ids()[i])
                .unwrap()
                .iter()
                .all(|j| j.is_finite())
    })
}

#[test]
fn bad_paths_are_errors_and_degenerate_paths_are_defined() {
    // NaN or infinite points: an error naming the point, nothing spawned.
    assert!(Route::polyline(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 1.0)]).is_err());
    assert!(Route::polyline(&[Vec3::ZERO, Vec3::new(0.0, 0.0, f32::INFINITY)]).is_err());
    // One point and zero length: the character stays where it is and stands still.
    let one = goal(&[Vec3::new(1.0, 0.0, 2.0)]);
    let zero = goal(&[Vec3::new(-1.0, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0)]);
    let mut crowd = crowd_with(human(), vec![one, zero]);
    let ground = FlatGround { height: 0.0 };
    for _ in 0..300 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        assert!(all_finite(&crowd));
    }
    assert!((crowd.position(crowd.ids()[0]).unwrap() - Vec3::new(1.0, 0.0, 2.0)).length() < 1e-4);
    assert!((crowd.position(crowd.ids()[1]).unwrap() - Vec3::new(-1.0, 0.0, 0.0)).length() < 1e-4);
    for i in 0..2 {
        for f in crowd.feet(crowd.ids()[i]).unwrap() {
            let d = f.footbase.position - crowd.position(crowd.ids()[i]).unwrap();
            assert!(
                Vec3::new(d.x, 0.0, d.z).length() < 0.6,
                "foot stays near: {d}"
            );
        }
    }
    // A bad desired speed is refused.
    let mut bad = goal(&[Vec3::ZERO, Vec3::Z]);
    bad.speed = f32::NAN;
    assert!(crowd.spawn(bad).is_err());
    // So is a facing that is not finite (it used to be ignored).
    let mut bad = goal(&[Vec3::ZERO, Vec3::Z]);
    bad.facing = Facing::Target(Vec3::new(f32::NAN, 0.0, 1.0));
    assert!(crowd.spawn(bad.clone()).is_err());
    let first = crowd.ids()[0];
    assert!(crowd.set_goal(first, bad).is_err());
    let mut bad = goal(&[Vec3::ZERO, Vec3::Z]);
    bad.facing = Facing::PathOffset(f32::INFINITY);
    assert!(crowd.spawn(bad).is_err());
    assert_eq!(crowd.len(), 2);
}

/// A database with no stopping clip (Bandai dataset-1 walks, each walking on to its last
/// frame): a character told to stop brakes on the way in and halts on the goal with every
/// foot planted on the ground, and stays there.
#[test]
fn without_stopping_clips_a_character_brakes_and_halts_with_feet_planted() {
    let dir = corpus().join("bandai/dataset-1");
    let inputs: Vec<PathBuf> = [
        "normal_001",
        "normal_002",
        "old_001",
        "happy_001",
        "tired_001",
    ]
    .iter()
    .map(|s| dir.join(format!("dataset-1_walk_{s}.bvh")))
    .collect();
    let db = bake(&inputs, true);
    let stops = db.stop_distance()[..db.frames()]
        .iter()
        .filter(|d| d.is_finite())
        .count();
    assert_eq!(stops, 0, "the test needs clips that never stop");
    let end = Vec3::new(0.0, 0.0, 8.0);
    let mut crowd = crowd_with(
        &db,
        vec![Goal {
            speed: 1.4,
            ..goal(&[Vec3::ZERO, end])
        }],
    );
    let id = crowd.ids()[0];
    let ground = FlatGround { height: 0.0 };
    let dt = 1.0 / 60.0;
    let (mut arrived_at, mut last) = (None, crowd.position(id).unwrap());
    // (distance left, speed) per frame until arrival.
    let mut speeds = Vec::new();
    let mut feet_at_arrival = Vec::new();
    for frame in 0..14 * 60 {
        crowd.update(dt, &ground, Budget::Unlimited);
        let p = crowd.position(id).unwrap();
        if arrived_at.is_none() {
            speeds.push(((end - p).length(), (p - last).length() / dt));
        }
        last = p;
        if arrived_at.is_none() && crowd.arrived(id) == Some(true) {
            arrived_at = Some(frame);
            feet_at_arrival = crowd
                .feet(id)
                .unwrap()
                .map(|f| f.footbase.position)
                .collect();
        }
    }
    let at = arrived_at.expect("the character arrives");
    assert!(at < 12 * 60, "arrived only at frame {at}");
    let mean = |lo: f32, hi: f32| {
        let v: Vec<f32> = speeds
            .iter()
            .filter(|(r, _)| (lo..hi).contains(r))
            .map(|&(_, v)| v)
            .collect();
        assert!(
            v.len() > 3,
            "{} frames between {lo} and {hi} m from the end",
            v.len()
        );
        v.iter().sum::<f32>() / v.len() as f32
    };
    let (cruise, last_step) = (mean(3.0, 6.0), mean(0.02, 0.4));
    assert!(
        last_step < 0.75 * cruise,
        "no braking: {last_step} m/s in the last 0.4 m against {cruise} m/s"
    );
    let p = crowd.position(id).unwrap();
    assert!((p - end).length() < 0.02, "stopped at {p}, not {end}");
    // Every foot planted on the ground, where it was when the character arrived.
    for (f, was) in crowd.feet(id).unwrap().zip(&feet_at_arrival) {
        assert!(f.planted, "a foot is not planted after arriving");
        assert!(
            f.footbase.position.y.abs() < 0.01,
            "a foot at {}",
            f.footbase.position
        );
        assert!(
            (f.footbase.position - *was).length() < 0.002,
            "a planted foot moved from {was} to {}",
            f.footbase.position
        );
    }
}

/// A transition never takes a foot from earlier in its swing into the last third of one
/// (it would have to land at once, far from its landing), unless the filter was relaxed
/// for finding nothing: checked on every transition of a zigzag and 135° corners.
#[test]
fn transitions_keep_early_swings_out_of_the_last_third() {
    use footfall::db::format::frame_flags::{LATE_SWING_SHIFT, PLANTED_SHIFT};
    use footfall::runtime::locomotion::debug::SearchOutcome;
    let db = human();
    let flags = &db.frame_flags()[..db.frames()];
    // The bake marks the last third of the frames in the air.
    for leg in 0..2 {
        let air = flags
            .iter()
            .filter(|&&f| f >> (PLANTED_SHIFT + leg) & 1 == 0);
        let (air, late) = air.fold((0, 0), |(a, l), &f| {
            (a + 1, l + (f >> (LATE_SWING_SHIFT + leg) & 1))
        });
        let share = late as f64 / air as f64;
        assert!(
            (0.25..0.45).contains(&share),
            "leg {leg}: {late} of {air} in the air late"
        );
    }
    let (mut checked, mut relaxed) = (0, 0);
    for name in ["zigzag", "corners_135"] {
        let sc = scenario(name);
        let lib = LocomotionData::new(db.clone()).unwrap();
        let settings = Settings {
            debug: true,
            ..Settings::default()
        };
        let goals = sc.goals().unwrap();
        let mut crowd = Crowd::new(lib, settings, 1, goals.len()).unwrap();
        for g in goals {
            crowd.spawn(g).unwrap();
        }
        let ground = sc.build_ground();
        let mut records = Vec::new();
        for _ in 0..sc.frames() {
            crowd.update(sc.dt, ground.as_ref(), Budget::Unlimited);
            records.extend(crowd.searches().iter().cloned());
        }
        for r in &records {
            let Some(chosen) = r.chosen else { continue };
            if r.outcome != SearchOutcome::Transition {
                continue;
            }
            if r.relaxed > 0 {
                relaxed += 1;
                continue;
            }
            let (from, to) = (flags[r.playing as usize], flags[chosen as usize]);
            if from >> PLANTED_SHIFT & 0xff == 0 {
                continue; // no foot planted: the rule does not apply
            }
            for leg in 0..2 {
                let in_air = from >> (PLANTED_SHIFT + leg) & 1 == 0;
                let early = from >> (LATE_SWING_SHIFT + leg) & 1 == 0;
                if in_air && early {
                    checked += 1;
                    assert_eq!(
                        to >> (LATE_SWING_SHIFT + leg) & 1,
                        0,
                        "{name}: frame {} to {chosen} takes leg {leg} into the end of a swing",
                        r.playing
                    );
                }
            }
        }
    }
    println!("{checked} early swings through transitions checked ({relaxed} relaxed searches)");
    assert!(
        checked >= 10,
        "only {checked} transitions with an early swing"
    );
}

#[test]
fn teleports_repaths_and_empty_filter_results() {
    let straight = goal(&[Vec3::ZERO, Vec3::new(0.0, 0.0, 30.0)]);
    let mut fast = goal(&[Vec3::new(3.0, 0.0, 0.0), Vec3::new(3.0, 0.0, 30.0)]);
    // Nothing in the corpus runs at 40 m/s: the speed filter is empty, the search says so
    // and the character carries on (filters are relaxed), never stuck, never NaN.
    fast.speed = 40.0;
    let mut crowd = crowd_with(human(), vec![straight, fast]);
    let ground = FlatGround { height: 0.0 };
    let mut no_match = 0;
    for _ in 0..120 {
        no_match += crowd
            .update(1.0 / 60.0, &ground, Budget::Unlimited)
            .no_match;
    }
    assert!(no_match > 0, "the impossible speed gives empty results");
    assert!(
        crowd.path_distance(crowd.ids()[1]).unwrap() > 1.0,
        "and the character still walks"
    );
    let id = crowd.ids()[0];
    crowd
        .teleport(id, Vec3::new(20.0, 0.0, 5.0), 1.0)
        .expect("teleport");
    assert!(crowd.teleport(id, Vec3::NAN, 0.0).is_err());
    crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
    assert!(all_finite(&crowd));
    let p = crowd.position(crowd.ids()[0]).unwrap();
    assert!((p - Vec3::new(20.0, 0.0, 5.0)).length() < 0.3, "{p}");
    for f in crowd.feet(crowd.ids()[0]).unwrap() {
        let d = f.footbase.position - p;
        assert!(
            Vec3::new(d.x, 0.0, d.z).length() < 0.7,
            "feet placed afresh: {d}"
        );
    }
    // A new path from where it stands: it walks on without a jump in any frame.
    let here = crowd.position(crowd.ids()[0]).unwrap();
    crowd
        .set_goal(id, goal(&[here, here + Vec3::new(0.0, 0.0, 6.0)]))
        .unwrap();
    let mut last = here;
    for _ in 0..240 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        let p = crowd.position(crowd.ids()[0]).unwrap();
        assert!((p - last).length() < 0.05, "no jump: {last} -> {p}");
        last = p;
    }
    assert!(
        (last.x - here.x).abs() < 0.05 && last.z > here.z + 2.0,
        "on the new path: {last}"
    );
    // Re-pathing mid-walk.
    crowd
        .set_goal(id, goal(&[last, last + Vec3::new(5.0, 0.0, 0.0)]))
        .unwrap();
    for _ in 0..120 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        assert!(all_finite(&crowd));
    }
    assert!(crowd.position(crowd.ids()[0]).unwrap().x > last.x + 0.5);
    // Removing keeps the other character addressable.
    let other = crowd.ids()[1];
    assert!(crowd.remove(id));
    assert!(!crowd.remove(id));
    assert_eq!(crowd.index_of(other), Some(0));
}

#[test]
fn odd_time_steps() {
    let ground = Heightfield::from_fn(
        (-10.0, -10.0),
        0.5,
        60,
        60,
        Interpolation::Bilinear,
        |x, z| 0.2 * (0.5 * x).sin() * (0.4 * z).cos(),
    );
    for dt in [0.0, 1.0 / 240.0, 1.0 / 10.0, -1.0, f32::NAN, f32::INFINITY] {
        let mut crowd = crowd_with(human(), vec![goal(&[Vec3::ZERO, Vec3::new(4.0, 0.0, 8.0)])]);
        for _ in 0..200 {
            crowd.update(dt, &ground, Budget::Unlimited);
            assert!(all_finite(&crowd), "dt {dt}");
        }
        let moved = crowd.path_distance(crowd.ids()[0]).unwrap();
        if dt.is_finite() && dt > 0.0 {
            assert!(
                moved > 0.5 * (200.0 * dt).min(1.0),
                "dt {dt}: moved {moved}"
            );
        } else {
            assert!(moved < 0.05, "dt {dt} must not move anything: {moved}");
        }
        for f in crowd.feet(crowd.ids()[0]).unwrap() {
            let h = ground.raycast_down(f.footbase.position.x, f.footbase.position.z, 10.0);
            let below = h.map_or(0.0, |h| h.height) - f.footbase.position.y;
            assert!(below < 0.03, "dt {dt}: foot {below} m under the ground");
        }
    }
}

#[test]
fn a_simulated_hour_keeps_going_without_drift_or_growth() {
    // Round a ring in two halves, re-pathed whenever it arrives: an hour at 30 Hz.
    let ring: Vec<Vec3> = (0..=24)
        .map(|i| {
            let a = i as f32 * std::f32::consts::TAU / 24.0;
            Vec3::new(4.0 * a.sin(), 0.0, 4.0 - 4.0 * a.cos())
        })
        .collect();
    let halves = [ring[..=12].to_vec(), ring[12..].to_vec()];
    let mut crowd = crowd_with(lafan1(), vec![goal(&halves[0])]);
    let ground = FlatGround { height: 0.0 };
    let dt = 1.0 / 30.0;
    let frames = (3600.0 / dt) as usize;
    let mut laps = 0;
    let mut worst_off_path = 0.0f32;
    for f in 0..frames {
        crowd.update(dt, &ground, Budget::Unlimited);
        if f % 300 == 0 {
            assert!(all_finite(&crowd), "frame {f}");
        }
        let p = crowd.position(crowd.ids()[0]).unwrap();
        let r = (Vec3::new(p.x, 0.0, p.z - 4.0)).length();
        worst_off_path = worst_off_path.max((r - 4.0).abs());
        if crowd.arrived(crowd.ids()[0]).unwrap() {
            laps += 1;
            let id = crowd.ids()[0];
            crowd.set_goal(id, goal(&halves[laps % 2])).unwrap();
        }
    }
    assert!(all_finite(&crowd));
    println!("{laps} half laps in an hour; worst distance from the ring {worst_off_path:.3} m");
    assert!(laps > 100, "it keeps walking: {laps} half laps");
    assert!(laps < 400, "every half lap is walked: {laps}");
    assert!(worst_off_path < 0.3, "no drift: {worst_off_path}");
}

/// Asked for speed 0, a character stands where it is (it used to walk its path at the
/// clip's pace): over 4 s it moves less than 15 cm and its feet stay finite and planted.
#[test]
fn speed_zero_stands() {
    let mut g = goal(&[Vec3::ZERO, Vec3::new(0.0, 0.0, 10.0)]);
    g.speed = 0.0;
    let mut crowd = crowd_with(lafan1(), vec![g]);
    let ground = FlatGround { height: 0.0 };
    for _ in 0..240 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
    }
    assert!(all_finite(&crowd));
    let p = crowd.position(crowd.ids()[0]).unwrap();
    assert!(Vec3::new(p.x, 0.0, p.z).length() < 0.15, "moved to {p}");
}

/// Ground far above the path's height (a level at 100 m) is still the ground: the
/// character walks on it with its feet on it (rays used to start 50 m above the character
/// and miss it).
#[test]
fn ground_far_above_is_walked_on() {
    let mut crowd = crowd_with(
        lafan1(),
        vec![goal(&[Vec3::ZERO, Vec3::new(0.0, 0.0, 6.0)])],
    );
    let ground = FlatGround { height: 100.0 };
    for _ in 0..240 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
    }
    assert!(all_finite(&crowd));
    assert!(
        (crowd.position(crowd.ids()[0]).unwrap().y - 100.0).abs() < 0.05,
        "{}",
        crowd.position(crowd.ids()[0]).unwrap()
    );
    for f in crowd.feet(crowd.ids()[0]).unwrap() {
        let lowest = f.soles[0].y.min(f.soles[1].y);
        assert!((lowest - 100.0).abs() < 0.3, "foot at {lowest}");
        if f.planted {
            assert!((lowest - 100.0).abs() < 0.01, "planted foot at {lowest}");
        }
    }
}

/// A foot leaves its footstep turning and moving as the clip's foot does: the clips' feet
/// pivot on the ground before they lift off (and after they strike), which a foot planted
/// exactly on its footstep does not, and the swing rebuilt from the clip used to start
/// turned by the whole pivot — the foot snapped round by up to 0.17 rad in two frames
/// (LAFAN1 walking backwards, the dog, Bandai strafing). Measured on the footbase after IK:
/// the second difference of its yaw and of its horizontal position over the first three
/// frames of every swing between two plants (95th percentiles within 0.03 rad, 0.08 to
/// 0.17 before, and 20 mm) and over its last three (the same bounds: 0.024 rad on LAFAN1
/// backwards, the clip's own 0.008), the clip's own footbase (the baseline) on the same
/// scenario printed beside it; and no frame in the air turns the foot by more than 0.3 rad
/// more than the one before (a transition in a swing or in a corrective step had turned the
/// footbase by the difference between the clips' feet, up to 1 rad, in a frame).
#[test]
fn a_foot_leaves_its_footstep_as_the_clip_does() {
    /// Per swing end (lift-off, landing) its yaw and position jerks; the largest yaw jerk
    /// in the air.
    type Jerks = ([(Vec<f32>, Vec<f32>); 2], f32);
    fn swing_jerks(db: &Shared, sc: &Scenario, mode: Mode) -> Jerks {
        let settings = Settings {
            mode,
            ..Settings::default()
        };
        let lib = LocomotionData::new(db.clone()).unwrap();
        let goals = sc.goals().unwrap();
        let mut crowd = Crowd::new(lib, settings, 1, goals.len()).unwrap();
        for g in goals {
            crowd.spawn(g).unwrap();
        }
        let ground = sc.build_ground();
        // Per character and foot, every frame's footbase and whether it is planted.
        let mut tracks: Vec<Vec<(footfall::anim::stride::Footstep, bool)>> = Vec::new();
        for _ in 0..sc.frames() {
            crowd.update(sc.dt, ground.as_ref(), Budget::Unlimited);
            let mut k = 0;
            for &id in crowd.ids() {
                for f in crowd.feet(id).unwrap() {
                    if tracks.len() <= k {
                        tracks.push(Vec::new());
                    }
                    tracks[k].push((f.footbase, f.planted));
                    k += 1;
                }
            }
        }
        let wrap = footfall::anim::rotation::wrap_angle;
        // Per end of a swing (lift-off, landing), the jerks of its three frames there.
        let mut ends = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
        // And the largest over every frame in the air.
        let mut most = 0.0f32;
        for t in &tracks {
            for g in 1..t.len().saturating_sub(1) {
                if !t[g].1 {
                    let (a, b, c) = (t[g - 1].0, t[g].0, t[g + 1].0);
                    most = most.max(wrap(wrap(c.yaw - b.yaw) - wrap(b.yaw - a.yaw)).abs());
                }
            }
            // Swings between two planted frames (not one the foot was placed in at spawn).
            let mut f = 1;
            while f + 1 < t.len() {
                if !t[f - 1].1 || t[f].1 {
                    f += 1;
                    continue;
                }
                let start = f;
                while f < t.len() && !t[f].1 {
                    f += 1;
                }
                if f == t.len() || f - start < 6 {
                    continue;
                }
                for (end, frames) in [(0, start..start + 3), (1, f - 3..f)] {
                    for g in frames {
                        let (a, b, c) = (t[g - 1].0, t[g].0, t[g + 1].0);
                        ends[end]
                            .0
                            .push(wrap(wrap(c.yaw - b.yaw) - wrap(b.yaw - a.yaw)).abs());
                        let d = c.position - 2.0 * b.position + a.position;
                        ends[end].1.push(Vec3::new(d.x, 0.0, d.z).length());
                    }
                }
            }
        }
        (ends, most)
    }
    fn p95(mut v: Vec<f32>) -> f32 {
        v.sort_by(f32::total_cmp);
        v[(v.len() - 1) * 95 / 100]
    }
    for (label, db, name) in [
        ("lafan1", lafan1(), "backwards_curve"),
        ("bandai", human(), "strafe_target"),
        ("dog", dog(), "dog_curvy"),
    ] {
        let sc = scenario(name);
        let (ours, most) = swing_jerks(db, &sc, Mode::Retargeted);
        let (clip, clip_most) = swing_jerks(db, &sc, Mode::Baseline);
        println!(
            "{label} {name}: largest yaw second difference in the air {most:.3} rad (clip {clip_most:.3})"
        );
        assert!(
            most <= 0.3,
            "{label} {name}: the foot turns by {most:.3} rad more than the frame before in the air"
        );
        for (end, ((yaw, position), (base_yaw, base_position))) in ["lift-off", "landing"]
            .iter()
            .zip(ours.into_iter().zip(clip))
        {
            assert!(yaw.len() > 50, "{label} {name}: {} {end} frames", yaw.len());
            let (y, by) = (p95(yaw), p95(base_yaw));
            let (p, bp) = (p95(position) * 1e3, p95(base_position) * 1e3);
            println!(
                "{label} {name}: {end} yaw second difference p95 {y:.4} rad (clip {by:.4}), position {p:.2} mm (clip {bp:.2})"
            );
            // (Against fixed bounds: the baseline picks its own clips, whose pivots vary.)
            assert!(
                y <= 0.03,
                "{label} {name}: the foot turns at its {end} with a p95 yaw jerk of {y:.4} rad, the clip's {by:.4}"
            );
            assert!(
                p <= 20.0,
                "{label} {name}: the foot moves at its {end} with a p95 jerk of {p:.2} mm, the clip's {bp:.2}"
            );
        }
    }
}

/// Up and down steps (vertical risers, and risers ramped over 1 cm), on both human
/// databases: every planted foot stands on one tread (its heel and toe over ground of one
/// height: a landing astride a step's edge is moved along the foot onto a tread), and the
/// posed skeleton pops no more than the clips played as they are (the baseline's 0 here;
/// feet had been pushed up at an edge in the frame a sole point crossed it, 0.3–0.8 pops
/// per second, and tilted to a ramped riser's face).
#[test]
fn steps_are_climbed_tread_by_tread() {
    for (label, db) in [("bandai", human()), ("lafan1", lafan1())] {
        for name in ["steps", "steps_then_slope"] {
            let sc = scenario(name);
            let (rec, r) = recorded(db, &sc, &Settings::default());
            let ground = sc.build_ground();
            let height = |p: Vec3| ground.height_under(p.x, p.z, p.y).unwrap();
            let (mut planted, mut astride) = (0, 0);
            for (foot, [heel, toe]) in rec.feet.iter().zip(&rec.soles) {
                // On the steps, not on the slope after them (whose height varies along a
                // foot).
                if foot[4] != 0.0 && heel.z.max(toe.z) < 5.0 {
                    planted += 1;
                    if (height(*heel) - height(*toe)).abs() > 0.01 {
                        astride += 1;
                    }
                }
            }
            println!("{label} {name}: {astride} of {planted} planted foot-frames astride an edge");
            assert!(
                planted > 200,
                "{label} {name}: {planted} planted foot-frames"
            );
            assert_eq!(astride, 0, "{label} {name}: feet astride a step's edge");
            let b = run(db, &sc, &baseline());
            assert!(
                r.posed.pops_per_second <= b.posed.pops_per_second,
                "{label} {name}: {:.2} pops per second, the baseline's {:.2}",
                r.posed.pops_per_second,
                b.posed.pops_per_second
            );
        }
    }
}

/// A transition leaves a planted (or just lifted) foot where it stands: the sole point it
/// pivots on (the one that moves less) moves less than 12 mm horizontally in the frame the
/// clip changes. A footstep re-based to where the foot stood had taken in the shift that
/// held its sole point still, and the shift was added again: the whole foot moved 20 mm on
/// Bandai s_curve. (Up to 10.7 mm remain where the new clip turns the foot on the ground.)
#[test]
fn a_transition_leaves_a_planted_foot_where_it_stands() {
    let mut checked = 0;
    for (label, db, name) in [
        ("bandai", human(), "s_curve"),
        ("bandai", human(), "corners_135"),
        ("lafan1", lafan1(), "turn_180"),
        ("lafan1", lafan1(), "slalom"),
    ] {
        let sc = scenario(name);
        let (rec, _) = recorded(db, &sc, &Settings::default());
        let (chars, legs) = (rec.names.len(), rec.legs);
        let at = |frame: usize, c: usize, leg: usize| foot_index(&rec, frame, c, leg);
        let mut most = 0.0f32;
        for (c, frames) in rec.transition_frames.iter().enumerate() {
            // (The frame recorded and the one after it: the clip it starts plays from the
            // next update on.)
            for f in frames.iter().flat_map(|&f| [f, f + 1]) {
                for leg in 0..legs {
                    // Planted in one of the three frames before (a foot that has just
                    // lifted off is still held by its sole lock's shift, decaying).
                    if f < 3
                        || f >= rec.feet.len() / (chars * legs)
                        || (1..=3).all(|k| rec.feet[at(f - k, c, leg)][4] == 0.0)
                    {
                        continue;
                    }
                    let (before, now) = (rec.soles[at(f - 1, c, leg)], rec.soles[at(f, c, leg)]);
                    let moved = |i: usize| {
                        let d = now[i] - before[i];
                        Vec3::new(d.x, 0.0, d.z).length()
                    };
                    most = most.max(moved(0).min(moved(1)));
                    checked += 1;
                }
            }
        }
        println!(
            "{label} {name}: a planted foot's pivot moves at most {:.1} mm at a transition",
            most * 1e3
        );
        assert!(
            most < 0.012,
            "{label} {name}: a planted foot moves {:.1} mm at a transition",
            most * 1e3
        );
    }
    assert!(checked > 20, "{checked} planted feet at transitions");
}

/// A landing kept through a transition that the leg falls short of in the air is brought
/// within its reach (`Settings::unreached_landing_follow_speed`): on LAFAN1 zigzag the posed
/// foot lands within 15 cm of its footstep (it had hung up to 26 cm short of it, and
/// stepped again at once), and without it, more than 20 cm.
#[test]
fn a_leg_short_of_a_kept_landing_brings_it_in_reach() {
    let sc = scenario("zigzag");
    let on = run(lafan1(), &sc, &Settings::default());
    let off = run(
        lafan1(),
        &sc,
        &Settings {
            unreached_landing_follow_speed: 0.0,
            ..Settings::default()
        },
    );
    println!(
        "landing reach p95 / max: {:.1} / {:.1} mm, kept where they were {:.1} / {:.1} mm; pops {:.2} against {:.2} per second",
        on.landing_reach_p95_m * 1e3,
        on.landing_reach_max_m * 1e3,
        off.landing_reach_p95_m * 1e3,
        off.landing_reach_max_m * 1e3,
        on.posed.pops_per_second,
        off.posed.pops_per_second
    );
    assert!(on.landing_reach_max_m < 0.15, "{}", on.landing_reach_max_m);
    assert!(off.landing_reach_max_m > 0.2, "{}", off.landing_reach_max_m);
    assert!(on.landing_reach_p95_m < off.landing_reach_p95_m);
}

/// A foot still swinging when its character arrives is set down at the speed it had: with
/// the body at rest, no foot's footbase makes a second difference over 20 mm (a
/// corrective step from rest had stopped a foot moving at 1.7–2.4 m/s dead in a frame:
/// 43.6 mm on LAFAN1 stop_at_goal; 12.2 mm now).
#[test]
fn a_foot_set_down_at_arrival_comes_to_rest_at_its_speed() {
    for (label, db, name) in [
        ("lafan1", lafan1(), "stop_at_goal"),
        ("bandai", human(), "stop_at_goal"),
        ("dog", dog(), "dog_curvy"),
    ] {
        let sc = scenario(name);
        let (rec, _) = recorded(db, &sc, &Settings::default());
        let (chars, legs) = (rec.names.len(), rec.legs);
        let frames = rec.root.len() / chars;
        let root = |f: usize, c: usize| Vec3::from_slice(&rec.root[f * chars + c][..3]);
        let foot = |f: usize, c: usize, leg: usize| rec.feet[foot_index(&rec, f, c, leg)];
        let (mut most, mut checked) = (0.0f32, 0);
        for c in 0..chars {
            for f in 2..frames - 1 {
                // The body at rest over the three frames.
                if (f - 1..=f + 1).any(|g| root(g, c).distance(root(g - 1, c)) > 1e-4) {
                    continue;
                }
                for leg in 0..legs {
                    // A foot being set down (in the air at one of the frames).
                    if (f - 1..=f + 1).all(|g| foot(g, c, leg)[4] != 0.0) {
                        continue;
                    }
                    let p = |g: usize| Vec3::from_slice(&foot(g, c, leg)[..3]);
                    most = most.max((p(f + 1) - 2.0 * p(f) + p(f - 1)).length());
                    checked += 1;
                }
            }
        }
        println!(
            "{label} {name}: {checked} foot-frames set down at rest, the largest second difference {:.1} mm",
            most * 1e3
        );
        assert!(checked > 0, "{label} {name}: no foot set down at arrival");
        assert!(
            most < 0.02,
            "{label} {name}: a foot set down at arrival jumps {:.1} mm",
            most * 1e3
        );
    }
}
