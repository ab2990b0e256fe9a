//! Queries, filters and results.

use std::ops::Range;

/// Which frames may be chosen. All conditions must hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    /// Every one of these `frame_flags` bits must be set (e.g. `TRANSITION_ALLOWED`).
    pub require_flags: u32,
    /// None of these bits may be set (e.g. `END_ZONE`).
    pub forbid_flags: u32,
    /// Every one of these tags must be set.
    pub require_tags: u64,
    /// At least one of these tags must be set (0: no condition).
    pub any_tags: u64,
    /// None of these tags may be set.
    pub forbid_tags: u64,
    /// Distance before the clip stops must lie in this range (e.g. at least the path left).
    pub stop_distance: Range<f32>,
    /// Root speed must lie in this range.
    pub speed: Range<f32>,
    /// Frames in these ranges are excluded (e.g. around the current frame); unused slots
    /// are empty ranges.
    pub exclude: [Range<u32>; 4],
}

impl Default for Filter {
    fn default() -> Self {
        Filter {
            require_flags: 0,
            forbid_flags: 0,
            require_tags: 0,
            any_tags: 0,
            forbid_tags: 0,
            stop_distance: f32::NEG_INFINITY..f32::INFINITY,
            speed: f32::NEG_INFINITY..f32::INFINITY,
            exclude: [0..0, 0..0, 0..0, 0..0],
        }
    }
}

impl Filter {
    /// The usual motion-matching filter: transitions only where a foot is planted and never
    /// into a clip's end zone.
    pub fn transitions() -> Filter {
        use crate::db::format::frame_flags;
        Filter {
            require_flags: frame_flags::TRANSITION_ALLOWED,
            forbid_flags: frame_flags::END_ZONE,
            ..Filter::default()
        }
    }

    /// Whether frame `frame` of `db` passes.
    pub fn admits(&self, db: &crate::db::Database, frame: usize) -> bool {
        self.accepts(
            frame as u32,
            db.frame_flags()[frame],
            db.frame_tags()[frame],
            db.stop_distance()[frame],
            db.speed()[frame],
        )
    }

    /// Whether a frame with these channel values passes.
    #[inline]
    pub fn accepts(&self, frame: u32, flags: u32, tags: u64, stop: f32, speed: f32) -> bool {
        flags & self.require_flags == self.require_flags
            && flags & self.forbid_flags == 0
            && tags & self.require_tags == self.require_tags
            && (self.any_tags == 0 || tags & self.any_tags != 0)
            && tags & self.forbid_tags == 0
            && in_range(&self.stop_distance, stop)
            && in_range(&self.speed, speed)
            && !self.exclude.iter().any(|r| r.contains(&frame))
    }
}

/// `start <= v < end`, where an infinite `end` includes +∞ values.
#[inline]
pub(crate) fn in_range(r: &Range<f32>, v: f32) -> bool {
    v >= r.start && (v < r.end || (r.end == f32::INFINITY && v == f32::INFINITY))
}

/// One search request.
#[derive(Debug, Clone, Copy)]
pub struct Query<'a> {
    /// The query vector, in the database's normalised, weighted feature space.
    pub features: &'a [f32],
    /// Per-dimension multipliers of the squared differences (`Schema::default_multipliers`).
    pub multipliers: &'a [f32],
    /// Which frames may be chosen.
    pub filter: &'a Filter,
    /// The frame playing now: it is scored first (if the filter accepts it) and seeds the
    /// search.
    pub current: Option<u32>,
    /// Added to the cost of every frame but the current one: the price of a transition
    /// (0: none).
    pub transition_cost: f32,
    /// Only frames whose cost (transition cost included) is at most this are candidates;
    /// if none is, the result is `NoMatch`. `f32::INFINITY` for no limit. A motion matcher
    /// passes the cost of continuing the clip it plays: a frame that does not beat that
    /// would not be played anyway, and the bound lets the search skip far more.
    pub max_cost: f32,
}

impl<'a> Query<'a> {
    /// A query for the frame nearest `features` among those `filter` accepts: no current
    /// frame, no transition cost, no cost limit.
    pub fn new(features: &'a [f32], multipliers: &'a [f32], filter: &'a Filter) -> Query<'a> {
        Query {
            features,
            multipliers,
            filter,
            current: None,
            transition_cost: 0.0,
            max_cost: f32::INFINITY,
        }
    }

    /// The same query with the frame playing now (see [`Query::current`]).
    pub fn with_current(self, frame: Option<u32>) -> Query<'a> {
        Query {
            current: frame,
            ..self
        }
    }

    /// The same query with a transition cost (see [`Query::transition_cost`]).
    pub fn with_transition_cost(self, cost: f32) -> Query<'a> {
        Query {
            transition_cost: cost,
            ..self
        }
    }

    /// The same query with a cost limit (see [`Query::max_cost`]).
    pub fn with_max_cost(self, cost: f32) -> Query<'a> {
        Query {
            max_cost: cost,
            ..self
        }
    }
}

/// The chosen frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Global frame index.
    pub frame: u32,
    /// Its cost (including the transition cost unless it is the current frame).
    pub cost: f32,
}

/// What a search found.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SearchResult {
    /// The best frame. `exact` is false when the budget ran out first: then it is the best
    /// found so far.
    Found {
        /// The match.
        best: Match,
        /// Whether the search finished.
        exact: bool,
    },
    /// No frame passes the filter (`exact`), or none was found before the budget ran out.
    NoMatch {
        /// Whether the search finished.
        exact: bool,
    },
    /// The query is malformed (wrong length, NaN or infinite values, negative multipliers).
    InvalidQuery,
    /// A batch did not reach this request within its budget; ask again next frame.
    #[default]
    Deferred,
}

impl SearchResult {
    /// The match, if any.
    pub fn best(&self) -> Option<Match> {
        match self {
            SearchResult::Found { best, .. } => Some(*best),
            _ => None,
        }
    }

    /// Whether the result is final (the search completed).
    pub fn is_exact(&self) -> bool {
        matches!(
            self,
            SearchResult::Found { exact: true, .. } | SearchResult::NoMatch { exact: true }
        )
    }
}
