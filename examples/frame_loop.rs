//! Embedding footfall in an engine's frame loop.
//!
//! ```sh
//! cargo run --release --example frame_loop                # bakes the bundled clips first
//! cargo run --release --example frame_loop -- DB.ffdb     # or opens a database you baked
//! ```
//!
//! At load time: memory-map the database (its search index baked in), make a crowd (its own
//! thread pool) and spawn characters with paths. Every frame: hand the crowd `dt`, the
//! ground and a search budget, then read back per character the root transform, the IK'd
//! footbases and joint positions, and the footsteps that landed (for sounds and decals).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use footfall::db::Database;
use footfall::runtime::ground::{Ground, Heightfield, Hit, Interpolation};
use footfall::runtime::locomotion::{Crowd, Facing, Goal, LocomotionData, Settings, Stick};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::Vec3;

/// The engine's physics stands behind the `Ground` trait; here, a heightfield.
struct EngineGround(Heightfield);

impl Ground for EngineGround {
    fn raycast_down(&self, x: f32, z: f32, from: f32) -> Option<Hit> {
        self.0.raycast_down(x, z, from)
    }
}

fn main() -> footfall::Result<()> {
    // Load time (may allocate, may take a while).
    let db = match std::env::args().nth(1) {
        Some(path) => Database::open(PathBuf::from(path))?,
        None => {
            let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/synth");
            let clips: Vec<PathBuf> = [
                "walk",
                "walk_slow",
                "walk_fast",
                "run",
                "start_stop",
                "turn_left_45",
                "turn_right_90",
                "turn_left_180",
                "strafe_left",
                "strafe_right",
                "walk_backward",
            ]
            .iter()
            .map(|n| dir.join(format!("{n}.bvh")))
            .collect();
            let config = footfall::offline::bake::BakeConfig {
                mirror: true,
                ..Default::default()
            };
            let (bytes, _) = footfall::offline::bake::bake_to_bytes(&clips, &config, &|| {})?;
            Database::from_bytes(&bytes)?
        }
    };
    let library = LocomotionData::new(db)?;
    let mut crowd = Crowd::new(library, Settings::default(), 2, 64)?;
    let ground = EngineGround(Heightfield::from_fn(
        (-20.0, -20.0),
        0.5,
        81,
        81,
        Interpolation::Bilinear,
        |x, z| 0.2 * (0.3 * x).sin() * (0.2 * z).cos(),
    ));
    for i in 0..16 {
        let x = (i % 4) as f32 * 3.0 - 4.5;
        let z = (i / 4) as f32 * 3.0 - 4.5;
        crowd.spawn(Goal {
            path: Route::spline(
                &[
                    Vec3::new(x, 0.0, z),
                    Vec3::new(x + 2.0, 0.0, z + 4.0),
                    Vec3::new(x - 1.0, 0.0, z + 8.0),
                ],
                0.1,
            )?,
            facing: if i % 5 == 0 {
                Facing::Target(Vec3::new(0.0, 0.0, 10.0))
            } else {
                Facing::Path
            },
            speed: 1.2,
            stop_at_end: true,
        })?;
    }

    // A player's character, steered by a scripted stick: forward, a circle, then let go.
    let player = crowd.spawn(Goal {
        path: Route::polyline(&[Vec3::new(0.0, 0.0, -8.0)])?,
        facing: Facing::Path,
        speed: 0.0,
        stop_at_end: false,
    })?;

    // The frame loop: no allocation, no I/O inside `update`.
    let dt = 1.0 / 60.0;
    let mut footsteps = 0;
    let mut worst = Duration::ZERO;
    for frame in 0..600 {
        let seconds = frame as f32 * dt;
        let stick = match frame {
            0..180 => Stick {
                velocity: Vec3::new(0.0, 0.0, 1.4),
                facing: None,
            },
            180..480 => {
                let a = 0.8 * (seconds - 3.0);
                Stick {
                    velocity: Vec3::new(a.sin(), 0.0, a.cos()) * 1.4,
                    facing: None,
                }
            }
            _ => Stick::default(),
        };
        crowd.steer(player, stick, dt)?;
        let t = Instant::now();
        let stats = crowd.update(dt, &ground, Budget::Time(Duration::from_micros(500)));
        worst = worst.max(t.elapsed());
        footsteps += crowd.events().len();
        if frame % 120 == 0 {
            let id = crowd.ids()[0];
            let (Some(p), Some(yaw), Some(feet)) =
                (crowd.position(id), crowd.yaw(id), crowd.feet(id))
            else {
                continue;
            };
            let feet: Vec<String> = feet
                .map(|f| {
                    let q = f.footbase.position;
                    format!(
                        "({:.2}, {:.2}, {:.2}){}",
                        q.x,
                        q.y,
                        q.z,
                        if f.planted { "*" } else { "" }
                    )
                })
                .collect();
            println!(
                "t={:4.1}s  character 0 at ({:.2}, {:.2}) yaw {:5.2}, feet {} | {} searches ({} forced), {} deferred",
                frame as f32 * dt,
                p.x,
                p.z,
                yaw,
                feet.join(" "),
                stats.requests,
                stats.forced,
                stats.deferred
            );
        }
        // The engine would now copy `crowd.local_pose(id, ..)` to the skinned meshes and
        // play a sound at every `crowd.events()` landing.
    }
    if let (Some(p), Some(yaw)) = (crowd.position(player), crowd.yaw(player)) {
        println!(
            "the stick-steered character ended at ({:.2}, {:.2}) facing {yaw:.2} rad",
            p.x, p.z
        );
    }
    let arrived = crowd
        .ids()
        .iter()
        .filter(|&&id| crowd.arrived(id) == Some(true))
        .count();
    println!(
        "{} characters, 600 frames: {footsteps} footsteps landed, {arrived} arrived; slowest frame {:.2} ms",
        crowd.len(),
        worst.as_secs_f64() * 1e3
    );
    Ok(())
}
