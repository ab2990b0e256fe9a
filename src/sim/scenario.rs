//! Scenario files: the ground, the characters and their paths (JSON).
//!
//! ```json
//! {
//!   "name": "zigzag",
//!   "dt": 0.016667,
//!   "duration": 12.0,
//!   "ground": { "flat": { "height": 0.0 } },
//!   "characters": [
//!     { "name": "walker", "path": [[0, 0], [2, 3], [0, 6]], "spline": false,
//!       "facing": "path", "speed": 1.3, "stop_at_end": true }
//!   ]
//! }
//! ```
//!
//! Grounds: `{"flat": {"height": h}}`; `{"profile": {"direction_deg": a, "points": [[along,
//! height], ...]}}` (a piecewise-linear height profile along a direction: slopes up and
//! down); `{"steps": {"direction_deg": a, "start": s, "rise": r, "run": d, "count": n}}`
//! (vertical risers); `{"terrain": {"amplitude": a, "wavelength": w, "seed": k}}` (rolling
//! hills). Facing: `"path"` or `{"target": [x, z]}`. Path points are `[x, z]` on the ground.

use std::path::Path as FsPath;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::runtime::ground::{FlatGround, Ground, Heightfield, Interpolation};
use crate::runtime::locomotion::{Facing, Goal};
use crate::runtime::route::Route;

/// A scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name (defaults to the file stem).
    #[serde(default)]
    pub name: String,
    /// Time step, seconds.
    pub dt: f32,
    /// Simulated time, seconds.
    pub duration: f32,
    /// The ground.
    pub ground: GroundSpec,
    /// The characters.
    pub characters: Vec<CharacterSpec>,
}

/// The ground of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum GroundSpec {
    /// A horizontal plane.
    Flat {
        /// Height.
        #[serde(default)]
        height: f32,
    },
    /// A height profile along a direction.
    Profile {
        /// Direction of the profile's axis (heading, degrees: 0 = +Z, 90 = +X).
        #[serde(default)]
        direction_deg: f32,
        /// `[along, height]` points, along increasing.
        points: Vec<[f32; 2]>,
    },
    /// A flight of steps along a direction.
    Steps {
        /// Direction of the climb (heading, degrees).
        #[serde(default)]
        direction_deg: f32,
        /// Where the first riser is, along the direction.
        start: f32,
        /// Height of each riser.
        rise: f32,
        /// Depth of each tread.
        run: f32,
        /// Number of steps.
        count: u32,
    },
    /// Rolling hills (sums of sines).
    Terrain {
        /// Height amplitude, metres.
        amplitude: f32,
        /// Wavelength, metres.
        wavelength: f32,
        /// Phase seed.
        #[serde(default)]
        seed: u32,
    },
}

/// The most frames a scenario may run.
pub const MAX_FRAMES: usize = 1_000_000;
/// The most characters in a scenario.
pub const MAX_CHARACTERS: usize = 100_000;
/// How far from the origin a path point or target may be, metres.
pub const MAX_COORDINATE: f32 = 1e6;
/// The fastest a character may be asked to move, m/s.
pub const MAX_SPEED: f32 = 50.0;

/// Facing in a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FacingSpec {
    /// Along the path.
    Path,
    /// Toward a point.
    Target([f32; 2]),
    /// Along the path turned by this many degrees (+ to the left): 180 walks backwards.
    PathOffsetDeg(f32),
}

/// One character of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CharacterSpec {
    /// Name.
    #[serde(default)]
    pub name: String,
    /// Route points `[x, z]`.
    pub path: Vec<[f32; 2]>,
    /// Smooth the path through its points (Catmull-Rom).
    #[serde(default)]
    pub spline: bool,
    /// Facing mode.
    #[serde(default = "default_facing")]
    pub facing: FacingSpec,
    /// Desired speed, m/s.
    pub speed: f32,
    /// Stop at the path's end.
    #[serde(default)]
    pub stop_at_end: bool,
    /// Stops on the way: `[index of a path point, seconds]`: the character stops on that
    /// point, stands that long, and walks on (in increasing point order).
    #[serde(default)]
    pub pauses: Vec<[f32; 2]>,
}

/// One character's goals in order: it walks `legs[0]`, stands `waits[0]` seconds once it
/// has arrived, walks `legs[1]`, and so on.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// The goals, one per stretch between pauses.
    pub legs: Vec<Goal>,
    /// How long it stands after each stretch but the last, seconds.
    pub waits: Vec<f32>,
}

fn default_facing() -> FacingSpec {
    FacingSpec::Path
}

impl CharacterSpec {
    /// The goal of walking `points` (character `i` of the scenario, for errors).
    fn goal(&self, i: usize, points: &[[f32; 2]], stop_at_end: bool) -> Result<Goal> {
        let points: Vec<Vec3> = points.iter().map(|p| Vec3::new(p[0], 0.0, p[1])).collect();
        let path = if self.spline {
            Route::spline(&points, 0.05)
        } else {
            Route::polyline(&points)
        }
        .map_err(|e| Error::InvalidArgument(format!("characters[{i}].path: {e}")))?;
        Ok(Goal {
            path,
            facing: match self.facing {
                FacingSpec::Path => Facing::Path,
                FacingSpec::Target([x, z]) => Facing::Target(Vec3::new(x, 0.0, z)),
                FacingSpec::PathOffsetDeg(deg) => Facing::PathOffset(deg.to_radians()),
            },
            speed: self.speed,
            stop_at_end,
        })
    }
}

impl Scenario {
    /// Reads a scenario file.
    pub fn read(path: &FsPath) -> Result<Scenario> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut s: Scenario = serde_json::from_str(&text)
            .map_err(|e| Error::InvalidArgument(format!("{}: {e}", path.display())))?;
        if s.name.is_empty() {
            s.name = path
                .file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        s.validate()
            .map_err(|e| Error::InvalidArgument(format!("{}: {e}", path.display())))?;
        Ok(s)
    }

    /// Checks the numbers (the paths are checked when the goals are built).
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.25) {
            return Err(format!("dt must be in (0, 0.25] s, got {}", self.dt));
        }
        if !(self.duration.is_finite() && self.duration >= 0.0 && self.duration <= 7200.0) {
            return Err(format!(
                "duration must be in [0, 7200] s, got {}",
                self.duration
            ));
        }
        if self.frames() > MAX_FRAMES {
            return Err(format!(
                "duration / dt gives {} frames, at most {MAX_FRAMES} (a longer run: several files)",
                self.frames()
            ));
        }
        if self.characters.len() > MAX_CHARACTERS {
            return Err(format!(
                "{} characters, at most {MAX_CHARACTERS}",
                self.characters.len()
            ));
        }
        let coordinate = |v: f32| v.is_finite() && v.abs() <= MAX_COORDINATE;
        for (i, c) in self.characters.iter().enumerate() {
            if !(c.speed.is_finite() && (0.0..=MAX_SPEED).contains(&c.speed)) {
                return Err(format!(
                    "characters[{i}].speed must be from 0 to {MAX_SPEED} m/s, got {}",
                    c.speed
                ));
            }
            if c.path.is_empty() {
                return Err(format!("characters[{i}].path has no points"));
            }
            if let Some(k) = c
                .path
                .iter()
                .position(|p| !p.iter().all(|&v| coordinate(v)))
            {
                return Err(format!(
                    "characters[{i}].path[{k}] must be finite and within {MAX_COORDINATE} m of the origin, got {:?}",
                    c.path[k]
                ));
            }
            match c.facing {
                FacingSpec::Target(t) if !t.iter().all(|&v| coordinate(v)) => {
                    return Err(format!(
                        "characters[{i}].facing.target must be finite and within {MAX_COORDINATE} m of the origin, got {t:?}"
                    ));
                }
                FacingSpec::PathOffsetDeg(d) if !(d.is_finite() && d.abs() <= 360.0) => {
                    return Err(format!(
                        "characters[{i}].facing.path_offset_deg must be from -360 to 360, got {d}"
                    ));
                }
                _ => {}
            }
        }
        let finite = |name: &str, v: f32, lo: f32, hi: f32| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("ground.{name} must be from {lo} to {hi}, got {v}"))
            }
        };
        match &self.ground {
            GroundSpec::Flat { height } => finite("flat.height", *height, -1e4, 1e4)?,
            GroundSpec::Profile {
                direction_deg,
                points,
            } => {
                finite("profile.direction_deg", *direction_deg, -360.0, 360.0)?;
                for p in points {
                    finite(
                        "profile.points (along)",
                        p[0],
                        -MAX_COORDINATE,
                        MAX_COORDINATE,
                    )?;
                    finite("profile.points (height)", p[1], -1e4, 1e4)?;
                }
            }
            GroundSpec::Steps {
                direction_deg,
                start,
                rise,
                run,
                count,
            } => {
                finite("steps.direction_deg", *direction_deg, -360.0, 360.0)?;
                finite("steps.start", *start, -MAX_COORDINATE, MAX_COORDINATE)?;
                finite("steps.rise", *rise, -10.0, 10.0)?;
                finite("steps.run", *run, 0.05, 100.0)?;
                if *count > 10_000 {
                    return Err(format!(
                        "ground.steps.count must be at most 10000, got {count}"
                    ));
                }
            }
            GroundSpec::Terrain {
                amplitude,
                wavelength,
                ..
            } => {
                finite("terrain.amplitude", *amplitude, 0.0, 1e3)?;
                finite("terrain.wavelength", *wavelength, 0.5, 1e5)?;
            }
        }
        Ok(())
    }

    /// Frames to simulate.
    pub fn frames(&self) -> usize {
        (self.duration / self.dt).round() as usize
    }

    /// The characters' goals: each one's whole path.
    pub fn goals(&self) -> Result<Vec<Goal>> {
        self.characters
            .iter()
            .enumerate()
            .map(|(i, c)| c.goal(i, &c.path, c.stop_at_end))
            .collect()
    }

    /// The characters' schedules: their paths cut at the pauses.
    pub fn schedules(&self) -> Result<Vec<Schedule>> {
        self.characters
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut legs = Vec::new();
                let mut waits = Vec::new();
                let mut from = 0usize;
                for (k, &[at, wait]) in c.pauses.iter().enumerate() {
                    let at = at as usize;
                    if at as f32 != c.pauses[k][0] || at <= from || at + 1 >= c.path.len() {
                        return Err(Error::InvalidArgument(format!(
                            "characters[{i}].pauses[{k}]: a path point index after the last                              pause's and before the path's end, got {}",
                            c.pauses[k][0]
                        )));
                    }
                    if !(wait.is_finite() && (0.0..=3600.0).contains(&wait)) {
                        return Err(Error::InvalidArgument(format!(
                            "characters[{i}].pauses[{k}]: seconds from 0 to 3600, got {wait}"
                        )));
                    }
                    legs.push(c.goal(i, &c.path[from..=at], true)?);
                    waits.push(wait);
                    from = at;
                }
                legs.push(c.goal(i, &c.path[from..], c.stop_at_end)?);
                Ok(Schedule { legs, waits })
            })
            .collect()
    }

    /// The ground, built over the area the paths cover (plus a margin).
    pub fn build_ground(&self) -> Box<dyn Ground> {
        let (mut lo, mut hi) = (Vec3::splat(-5.0), Vec3::splat(5.0));
        for c in &self.characters {
            for p in &c.path {
                if p[0].is_finite() && p[1].is_finite() {
                    lo = lo.min(Vec3::new(p[0], 0.0, p[1]));
                    hi = hi.max(Vec3::new(p[0], 0.0, p[1]));
                }
            }
        }
        let margin = 6.0;
        let origin = (lo.x - margin, lo.z - margin);
        let size = (hi - lo) + Vec3::splat(2.0 * margin);
        let grid = |cell: f32, interpolation, f: &dyn Fn(f32, f32) -> f32| -> Box<dyn Ground> {
            let nx = ((size.x / cell).ceil() as usize + 1).min(4096);
            let nz = ((size.z / cell).ceil() as usize + 1).min(4096);
            Box::new(Heightfield::from_fn(origin, cell, nx, nz, interpolation, f))
        };
        let along = |deg: f32| {
            let (s, c) = deg.to_radians().sin_cos();
            move |x: f32, z: f32| x * s + z * c
        };
        match self.ground.clone() {
            GroundSpec::Flat { height } => Box::new(FlatGround { height }),
            GroundSpec::Profile {
                direction_deg,
                points,
            } => {
                let a = along(direction_deg);
                // 5 cm cells: a riser in the profile stays a riser, not a ramp.
                grid(0.05, Interpolation::Bilinear, &move |x, z| {
                    profile(&points, a(x, z))
                })
            }
            GroundSpec::Steps {
                direction_deg,
                start,
                rise,
                run,
                count,
            } => {
                let a = along(direction_deg);
                grid(0.02, Interpolation::Nearest, &move |x, z| {
                    let u = a(x, z) - start;
                    if u < 0.0 {
                        0.0
                    } else {
                        rise * ((u / run.max(0.05)).floor() + 1.0).min(count as f32)
                    }
                })
            }
            GroundSpec::Terrain {
                amplitude,
                wavelength,
                seed,
            } => {
                let k = std::f32::consts::TAU / wavelength.max(0.5);
                let ph = seed as f32 * 1.7;
                grid(0.25, Interpolation::Bilinear, &move |x, z| {
                    amplitude
                        * 0.5
                        * ((k * x + ph).sin() * (0.7 * k * z + 0.3 * ph).cos()
                            + 0.5 * (1.3 * k * (x + z) + 2.0 * ph).sin())
                })
            }
        }
    }
}

fn profile(points: &[[f32; 2]], u: f32) -> f32 {
    match points {
        [] => 0.0,
        [p] => p[1],
        _ => {
            if u <= points[0][0] {
                return points[0][1];
            }
            for w in points.windows(2) {
                let (a, b) = (w[0], w[1]);
                if u <= b[0] {
                    let t = if b[0] > a[0] {
                        (u - a[0]) / (b[0] - a[0])
                    } else {
                        1.0
                    };
                    return a[1] + (b[1] - a[1]) * t;
                }
            }
            points[points.len() - 1][1]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Scenario {
        serde_json::from_str(
            r#"{"name": "t", "dt": 0.0166667, "duration": 5, "ground": {"flat": {"height": 0}},
                "characters": [{"path": [[0, 0], [0, 5]], "speed": 1.0}]}"#,
        )
        .unwrap()
    }

    #[test]
    fn a_spline_too_long_to_sample_is_an_error_not_gigabytes() {
        // Found by fuzzing (scenario_settings, out of memory at 2 GB after 8.8 million
        // executions): a spiral with points 380 and 690 km out, splined every 5 cm, asked
        // for 43 million samples.
        let mut s = base();
        s.characters[0].path = vec![
            [0.0, 0.0],
            [383676.0, -0.6],
            [-1.35, -693523.0],
            [0.0, -3.8],
        ];
        s.characters[0].spline = true;
        assert!(s.validate().is_ok(), "every point is in range");
        let started = std::time::Instant::now();
        let e = s.goals().unwrap_err().to_string();
        assert!(
            e.contains("characters[0].path") && e.contains("points"),
            "{e}"
        );
        assert!(started.elapsed().as_secs_f64() < 1.0);
    }

    #[test]
    fn every_number_of_a_scenario_is_checked_and_named() {
        assert!(base().validate().is_ok());
        type Change = fn(&mut Scenario);
        let cases: [(Change, &str); 12] = [
            (|s| s.dt = 1e-9, "frames"),
            (|s| s.duration = 1e9, "duration"),
            (|s| s.characters[0].speed = f32::NAN, "characters[0].speed"),
            (|s| s.characters[0].speed = 1e4, "characters[0].speed"),
            (
                |s| s.characters[0].path[1] = [2e6, 0.0],
                "characters[0].path[1]",
            ),
            (|s| s.characters[0].path.clear(), "characters[0].path"),
            (
                |s| s.characters[0].facing = FacingSpec::Target([f32::INFINITY, 0.0]),
                "facing.target",
            ),
            (
                |s| s.characters[0].facing = FacingSpec::PathOffsetDeg(f32::NAN),
                "path_offset_deg",
            ),
            (
                |s| s.ground = GroundSpec::Flat { height: f32::NAN },
                "flat.height",
            ),
            (
                |s| {
                    s.ground = GroundSpec::Steps {
                        direction_deg: 0.0,
                        start: 1.0,
                        rise: 0.1,
                        run: 0.0,
                        count: 3,
                    }
                },
                "steps.run",
            ),
            (
                |s| {
                    s.ground = GroundSpec::Terrain {
                        amplitude: 1.0,
                        wavelength: f32::INFINITY,
                        seed: 0,
                    }
                },
                "terrain.wavelength",
            ),
            (
                |s| s.characters = vec![s.characters[0].clone(); MAX_CHARACTERS + 1],
                "characters",
            ),
        ];
        for (change, field) in cases {
            let mut s = base();
            change(&mut s);
            let e = s.validate().expect_err(field);
            assert!(e.contains(field), "{field}: {e}");
        }
    }
}
