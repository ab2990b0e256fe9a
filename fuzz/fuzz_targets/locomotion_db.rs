//! Fuzzes the runtime on damaged databases: arbitrary bytes (seeded with small baked
//! databases) opened, validated by `LocomotionData::new`, then a crowd of two characters
//! spawned on paths and updated for a few frames. Everything must return `Ok` or `Err`,
//! never panic, and a crowd that runs must stay finite. Like `open_db`, each input is also
//! tried with its header checksums recomputed, to reach what lies behind them.

#![no_main]

use footfall::db::Database;
use footfall::runtime::ground::FlatGround;
use footfall::runtime::locomotion::{Crowd, Facing, Goal, LocomotionData, Settings};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::Vec3;
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;
use common::with_checksums_fixed;

fuzz_target!(|data: &[u8]| {
    run(data);
    if let Some(fixed) = with_checksums_fixed(data) {
        run(&fixed);
    }
});

fn run(data: &[u8]) {
    let Ok(db) = Database::from_bytes(data) else {
        return;
    };
    let Ok(lib) = LocomotionData::new(db) else {
        return;
    };
    let Ok(mut crowd) = Crowd::new(lib, Settings::default(), 1, 2) else {
        return;
    };
    for (i, bend) in [(0, 0.0f32), (1, 2.0)] {
        let x = i as f32;
        let path = Route::polyline(&[
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x, 0.0, 3.0),
            Vec3::new(x + bend, 0.0, 5.0),
        ])
        .unwrap();
        let goal = Goal {
            path,
            facing: Facing::Path,
            speed: 1.2,
            stop_at_end: true,
        };
        crowd.spawn(goal).unwrap();
    }
    let ground = FlatGround { height: 0.0 };
    for _ in 0..12 {
        crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
    }
    for &id in crowd.ids() {
        let p = crowd.position(id).expect("a spawned character answers");
        assert!(p.is_finite(), "character {id:?} at {p}");
        assert!(crowd.yaw(id).is_some_and(f32::is_finite));
        for f in crowd.feet(id).expect("a spawned character answers") {
            assert!(f.footbase.position.is_finite() && f.target.position.is_finite());
        }
    }
}
