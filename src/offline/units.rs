//! Length units of motion-capture files, and the heuristic that guesses them.
//!
//! BVH files carry no unit. An explicit scale always wins; otherwise footfall measures the
//! skeleton's **standing height** in file units, the median over the clip of the vertical
//! extent of all joints (feet to head joint), and picks the unit that brings it closest,
//! on a log scale, to the typical value for the body plan: 1.35 m for a biped and 0.40 m for
//! a quadruped (the corpus measures 1.26 to 1.38 m for five human conventions and 0.39 m for
//! the MANN dog). Adjacent candidate units differ by at least a factor of 2.2, so the guess is
//! right for any character within a factor of about 1.5 of the typical height
//! (humans 0.9 to 2.0 m, quadrupeds 0.27 to 0.6 m and more in centimetres).

use crate::anim::PoseColumns;

/// A length unit found in motion-capture files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// Metres (GAMES-105).
    Metres,
    /// Centimetres (Bandai, LAFAN1, MANN).
    Centimetres,
    /// Millimetres.
    Millimetres,
    /// Inches.
    Inches,
    /// CMU ASF units (1 unit = 0.056444 m; cgspeed's BVH conversion).
    CmuUnits,
    /// A glTF file's metres (after its node transforms), off by a power of ten: `10^k`
    /// metres per unit (`k = 0`: the metres the glTF specification says).
    GltfScaled(i8),
}

impl Unit {
    /// All candidates of the heuristic.
    pub const ALL: [Unit; 5] = [
        Unit::Metres,
        Unit::Centimetres,
        Unit::Millimetres,
        Unit::Inches,
        Unit::CmuUnits,
    ];

    /// Metres per unit.
    pub fn to_metres(self) -> f32 {
        match self {
            Unit::Metres => 1.0,
            Unit::Centimetres => 0.01,
            Unit::Millimetres => 0.001,
            Unit::Inches => 0.0254,
            Unit::CmuUnits => 0.056444,
            Unit::GltfScaled(k) => 10f32.powi(k as i32),
        }
    }

    /// The candidates for a glTF file: its metres, or those off by up to a hundred.
    pub const GLTF: [Unit; 5] = [
        Unit::GltfScaled(0),
        Unit::GltfScaled(1),
        Unit::GltfScaled(-1),
        Unit::GltfScaled(2),
        Unit::GltfScaled(-2),
    ];

    /// Human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            Unit::Metres => "metres",
            Unit::Centimetres => "centimetres",
            Unit::Millimetres => "millimetres",
            Unit::Inches => "inches",
            Unit::CmuUnits => "CMU units",
            Unit::GltfScaled(0) => "metres (glTF)",
            Unit::GltfScaled(1) => "glTF metres x 10",
            Unit::GltfScaled(2) => "glTF metres x 100",
            Unit::GltfScaled(-1) => "glTF metres / 10",
            Unit::GltfScaled(-2) => "glTF metres / 100",
            Unit::GltfScaled(_) => "glTF metres x a power of ten",
        }
    }
}

/// Typical standing height (median vertical joint extent) of a biped, metres.
pub const BIPED_STANDING_HEIGHT: f32 = 1.35;
/// Typical standing height of a quadruped, metres.
pub const QUADRUPED_STANDING_HEIGHT: f32 = 0.40;

/// Median over (up to 64 evenly spaced) frames of the vertical extent of all joints, in the
/// poses' units.
pub fn standing_height(model: &PoseColumns) -> f32 {
    let n = model.frames();
    if n == 0 || model.joints() == 0 {
        return 0.0;
    }
    let step = n.div_ceil(64).max(1);
    let mut extents: Vec<f32> = (0..n)
        .step_by(step)
        .map(|f| {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for j in 0..model.joints() {
                let y = model.translation(j, f).y;
                lo = lo.min(y);
                hi = hi.max(y);
            }
            hi - lo
        })
        .collect();
    extents.sort_by(f32::total_cmp);
    extents[extents.len() / 2]
}

/// The unit whose conversion brings `height` (file units) closest to `expected` metres.
pub fn guess_unit(height: f32, expected: f32) -> Unit {
    guess_unit_among(height, expected, &Unit::ALL)
}

/// [`guess_unit`] among `candidates` (not empty; the first wins a tie).
pub fn guess_unit_among(height: f32, expected: f32, candidates: &[Unit]) -> Unit {
    let score = |u: Unit| ((height * u.to_metres()) / expected).ln().abs();
    candidates
        .iter()
        .copied()
        .min_by(|a, b| score(*a).total_cmp(&score(*b)))
        .expect("candidates are not empty")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guesses_the_corpus_units() {
        // Standing heights measured on the corpus, in file units.
        assert_eq!(guess_unit(138.2, BIPED_STANDING_HEIGHT), Unit::Centimetres);
        assert_eq!(guess_unit(126.3, BIPED_STANDING_HEIGHT), Unit::Centimetres);
        assert_eq!(guess_unit(23.7, BIPED_STANDING_HEIGHT), Unit::CmuUnits);
        assert_eq!(guess_unit(1.342, BIPED_STANDING_HEIGHT), Unit::Metres);
        assert_eq!(
            guess_unit(38.9, QUADRUPED_STANDING_HEIGHT),
            Unit::Centimetres
        );
        assert_eq!(guess_unit(53.0, BIPED_STANDING_HEIGHT), Unit::Inches);
        assert_eq!(guess_unit(1350.0, BIPED_STANDING_HEIGHT), Unit::Millimetres);
    }
}
