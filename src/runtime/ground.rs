//! The ground: a downward ray cast answering height and normal.

use glam::Vec3;

/// Where a downward ray meets the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ground height at the ray, metres.
    pub height: f32,
    /// Unit surface normal.
    pub normal: Vec3,
}

/// Anything the feet can stand on.
pub trait Ground: Sync {
    /// Casts a ray straight down at (`x`, `z`) from height `from`; `None` if no ground lies
    /// below `from` (or the input is not finite).
    fn raycast_down(&self, x: f32, z: f32, from: f32) -> Option<Hit>;

    /// The ground under a point at height `y`: the first surface below `y + 50` m (a step or
    /// a slope up ahead is found), else the highest one at (`x`, `z`), however far above:
    /// ground 100 m up is still the ground.
    fn ground_under(&self, x: f32, z: f32, y: f32) -> Option<Hit> {
        self.raycast_down(x, z, y + 50.0)
            .or_else(|| self.raycast_down(x, z, f32::MAX))
    }

    /// The height of [`Ground::ground_under`] (a ground may answer it without working out
    /// the normal).
    fn height_under(&self, x: f32, z: f32, y: f32) -> Option<f32> {
        self.ground_under(x, z, y).map(|h| h.height)
    }
}

/// A horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatGround {
    /// Its height.
    pub height: f32,
}

impl Ground for FlatGround {
    fn raycast_down(&self, x: f32, z: f32, from: f32) -> Option<Hit> {
        (x.is_finite() && z.is_finite() && from >= self.height).then_some(Hit {
            height: self.height,
            normal: Vec3::Y,
        })
    }
}

/// How a heightfield is sampled between its grid points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Bilinear: slopes.
    Bilinear,
    /// The nearest cell's height: flat treads and vertical risers (steps).
    Nearest,
}

/// Heights on a regular grid in x and z; outside the grid the edge continues.
#[derive(Debug, Clone, PartialEq)]
pub struct Heightfield {
    origin: (f32, f32),
    cell: f32,
    nx: usize,
    nz: usize,
    heights: Vec<f32>,
    interpolation: Interpolation,
}

impl Heightfield {
    /// A grid of `nx × nz` points `cell` metres apart from `origin` (x, z), with heights
    /// from `f(x, z)`. Non-finite heights become 0.
    pub fn from_fn(
        origin: (f32, f32),
        cell: f32,
        nx: usize,
        nz: usize,
        interpolation: Interpolation,
        f: impl Fn(f32, f32) -> f32,
    ) -> Heightfield {
        let (nx, nz) = (nx.max(2), nz.max(2));
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let mut heights = Vec::with_capacity(nx * nz);
        for j in 0..nz {
            for i in 0..nx {
                let h = f(origin.0 + i as f32 * cell, origin.1 + j as f32 * cell);
                heights.push(if h.is_finite() { h } else { 0.0 });
            }
        }
        Heightfield {
            origin,
            cell,
            nx,
            nz,
            heights,
            interpolation,
        }
    }

    fn h(&self, i: usize, j: usize) -> f32 {
        self.heights[j.min(self.nz - 1) * self.nx + i.min(self.nx - 1)]
    }

    /// The grid coordinates of (`x`, `z`), clamped to the grid.
    #[inline]
    fn grid(&self, x: f32, z: f32) -> (f32, f32) {
        (
            ((x - self.origin.0) / self.cell).clamp(0.0, (self.nx - 1) as f32),
            ((z - self.origin.1) / self.cell).clamp(0.0, (self.nz - 1) as f32),
        )
    }

    /// The cell around grid coordinates (`gx`, `gz`): the fractions across it and its four
    /// corner heights.
    #[inline]
    fn cell_at(&self, gx: f32, gz: f32) -> (f32, f32, [f32; 4]) {
        // Grid coordinates are clamped to be non-negative, so truncation is their floor
        // (and NaN becomes 0 either way).
        let (i, j) = (
            (gx as usize).min(self.nx - 2),
            (gz as usize).min(self.nz - 2),
        );
        let nx = self.nx;
        let cell = &self.heights[j * nx + i..][..nx + 2];
        let corners = [cell[0], cell[1], cell[nx], cell[nx + 1]];
        (gx - i as f32, gz - j as f32, corners)
    }

    /// Bilinear height across a cell.
    #[inline]
    fn bilinear(u: f32, v: f32, [h00, h10, h01, h11]: [f32; 4]) -> f32 {
        (h00 * (1.0 - u) + h10 * u) * (1.0 - v) + (h01 * (1.0 - u) + h11 * u) * v
    }

    /// Height at (`x`, `z`) (the height of [`Heightfield::sample`], without its normal).
    pub fn height(&self, x: f32, z: f32) -> f32 {
        let (gx, gz) = self.grid(x, z);
        match self.interpolation {
            Interpolation::Nearest => self.h(gx.round() as usize, gz.round() as usize),
            Interpolation::Bilinear => {
                let (u, v, corners) = self.cell_at(gx, gz);
                Self::bilinear(u, v, corners)
            }
        }
    }

    /// Height and normal at (`x`, `z`).
    pub fn sample(&self, x: f32, z: f32) -> Hit {
        let (gx, gz) = self.grid(x, z);
        match self.interpolation {
            Interpolation::Nearest => Hit {
                height: self.h(gx.round() as usize, gz.round() as usize),
                normal: Vec3::Y,
            },
            Interpolation::Bilinear => {
                let (u, v, corners) = self.cell_at(gx, gz);
                let [h00, h10, h01, h11] = corners;
                let height = Self::bilinear(u, v, corners);
                let dhdx = ((h10 - h00) * (1.0 - v) + (h11 - h01) * v) / self.cell;
                let dhdz = ((h01 - h00) * (1.0 - u) + (h11 - h10) * u) / self.cell;
                Hit {
                    height,
                    normal: Vec3::new(-dhdx, 1.0, -dhdz).normalize(),
                }
            }
        }
    }
}

impl Ground for Heightfield {
    fn raycast_down(&self, x: f32, z: f32, from: f32) -> Option<Hit> {
        if !(x.is_finite() && z.is_finite()) || from.is_nan() {
            return None;
        }
        let hit = self.sample(x, z);
        (from >= hit.height).then_some(hit)
    }

    fn height_under(&self, x: f32, z: f32, _y: f32) -> Option<f32> {
        // Every height is finite: the second cast of `ground_under`, from the top, always
        // meets the ground.
        (x.is_finite() && z.is_finite()).then(|| self.height(x, z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heights_only_query_answers_the_height_of_a_full_one() {
        let hf = Heightfield::from_fn(
            (-3.0, -2.0),
            0.37,
            19,
            23,
            Interpolation::Bilinear,
            |x, z| (0.7 * x).sin() * (0.3 * z).cos() + 0.1 * x,
        );
        let near =
            Heightfield::from_fn((0.0, 0.0), 1.0, 4, 4, Interpolation::Nearest, |x, z| x + z);
        let flat = FlatGround { height: 0.25 };
        let grounds: [&dyn Ground; 3] = [&hf, &near, &flat];
        let mut rng = crate::search::sample::XorShift::new(7);
        for g in grounds {
            for _ in 0..2000 {
                let (x, z, y) = (
                    12.0 * rng.unit() - 6.0,
                    14.0 * rng.unit() - 7.0,
                    200.0 * rng.unit() - 100.0,
                );
                let full = g.ground_under(x, z, y).map(|h| h.height);
                assert_eq!(g.height_under(x, z, y), full, "at {x} {z} {y}");
            }
            for (x, z) in [(f32::NAN, 0.0), (0.0, f32::INFINITY)] {
                assert_eq!(g.height_under(x, z, 0.0), None);
            }
            assert_eq!(
                g.height_under(0.5, 0.5, f32::NAN),
                g.ground_under(0.5, 0.5, f32::NAN).map(|h| h.height)
            );
        }
    }

    #[test]
    fn flat_slopes_and_steps() {
        let flat = FlatGround { height: 0.5 };
        assert_eq!(flat.raycast_down(1.0, 2.0, 3.0).unwrap().height, 0.5);
        assert!(flat.raycast_down(1.0, 2.0, 0.0).is_none());
        assert!(flat.raycast_down(f32::NAN, 2.0, 3.0).is_none());

        // A 10 % slope rising along +x.
        let slope = Heightfield::from_fn(
            (-5.0, -5.0),
            0.5,
            21,
            21,
            Interpolation::Bilinear,
            |x, _| 0.1 * x,
        );
        let h = slope.raycast_down(1.3, 0.7, 10.0).unwrap();
        assert!((h.height - 0.13).abs() < 1e-5);
        assert!((h.normal - Vec3::new(-0.1, 1.0, 0.0).normalize()).length() < 1e-5);
        // Outside the grid the edge continues.
        assert!((slope.sample(100.0, 0.0).height - 0.5).abs() < 1e-5);

        // Stairs: 15 cm risers every 30 cm along +z, flat treads.
        let stairs =
            Heightfield::from_fn((0.0, 0.0), 0.05, 20, 100, Interpolation::Nearest, |_, z| {
                0.15 * (z / 0.3).floor()
            });
        assert_eq!(stairs.sample(0.2, 0.1).height, 0.0);
        assert!((stairs.sample(0.2, 0.4).height - 0.15).abs() < 1e-6);
        assert_eq!(stairs.sample(0.2, 0.4).normal, Vec3::Y);
    }
}
