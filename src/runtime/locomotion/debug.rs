//! Debug recording: what every search of a frame asked, what it chose and why, with the
//! cost broken down by feature group and the runners-up (`Settings::debug`;
//! [`Crowd::searches`](super::Crowd::searches), `footfall simulate --debug`).
//!
//! Recording allocates and scans the database once per search for the runners-up (a
//! reference scan, not the pruned search): it is for looking at a run, not for shipping.

use super::data::LocomotionData;
use crate::search::Filter;

/// How many runners-up a record keeps.
pub const RUNNERS_UP: usize = 5;

/// What came of a search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchOutcome {
    /// The first pick of a spawned or teleported character.
    First,
    /// A transition to the chosen frame.
    Transition,
    /// The chosen frame was the playing one or its neighbour: the clip plays on.
    SameFrame,
    /// Continuing the playing frame cost no more than the best other frame.
    ContinuingCheaper,
    /// The search, bounded by the cost of continuing, found nothing cheaper.
    NothingCheaper,
    /// No frame passed the filter (it is relaxed for the next search).
    NoMatch,
    /// The budget deferred the search to a later frame.
    Deferred,
    /// The query was not finite.
    InvalidQuery,
}

/// Cost of one feature group for the chosen frame and for continuing.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GroupCost {
    /// The group's name in the schema (`trajectory_position`, `foot_position`, ...).
    pub group: String,
    /// Its weighted squared distance for the chosen frame.
    pub chosen: f32,
    /// The same for the playing frame (what continuing would cost, before the transition
    /// cost).
    pub playing: f32,
}

/// One search, as recorded.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SearchRecord {
    /// The crowd's frame counter when the search ran.
    pub tick: u64,
    /// The character.
    pub character: u32,
    /// Database frame playing when it searched.
    pub playing: u32,
    /// Whether the request was forced (clip ending, new path, first frame, long wait).
    pub forced: bool,
    /// Frames it had waited.
    pub waited: u32,
    /// How many of the filter's conditions had been dropped after searches that found
    /// nothing (0: the full filter; 4: only the playing frames excluded).
    pub relaxed: u8,
    /// What came of it.
    pub outcome: SearchOutcome,
    /// The frame the search chose, if any.
    pub chosen: Option<u32>,
    /// Its cost as the search scored it (the transition cost included).
    pub cost: f32,
    /// The cost of continuing the playing frame (+∞ when continuing was not allowed).
    pub continue_cost: f32,
    /// Whether the search ran to the end (else the budget cut it short).
    pub exact: bool,
    /// Per feature group: the chosen frame's cost and the playing frame's.
    pub groups: Vec<GroupCost>,
    /// The best frames the filter admits by a reference scan, cheapest first, as
    /// `(frame, cost)`, scored as the search scores them (the transition cost added to every
    /// frame but the playing one): the chosen frame comes first when the search was exact
    /// and unbounded; runners-up from the same clip within 10 frames of a better one are
    /// left out.
    pub candidates: Vec<(u32, f32)>,
    /// The filter, in words.
    pub filter: String,
    /// The trajectory the query asked for, as `[x, z]` points in metres in the character's
    /// frame at the search (+Z ahead, +X to its left), at the schema's sample distances (or
    /// times, with time samples).
    pub desired: Vec<[f32; 2]>,
    /// The chosen frame's own trajectory at the same samples (empty when nothing was
    /// chosen).
    pub matched: Vec<[f32; 2]>,
    /// The query itself: every feature dimension as stored (normalised and weighted, the
    /// space of `footfall export-features`).
    pub query: Vec<f32>,
}

/// The `[x, z]` trajectory points stored in `values(d)` over the trajectory position
/// dimensions `dims` (pairs), in metres.
pub(super) fn trajectory(
    lib: &LocomotionData,
    dims: std::ops::Range<usize>,
    value: impl Fn(usize) -> f32,
) -> Vec<[f32; 2]> {
    dims.step_by(2)
        .map(|d| {
            [
                lib.denormalise(d, value(d)),
                lib.denormalise(d + 1, value(d + 1)),
            ]
        })
        .collect()
}

/// The filter in words: flags, tags and ranges that are set.
pub(super) fn describe(filter: &Filter) -> String {
    use crate::db::format::frame_flags::{
        END_ZONE, LATE_SWING_SHIFT, PLANTED_SHIFT, TRANSITION_ALLOWED,
    };
    let mut parts = Vec::new();
    if filter.require_flags & TRANSITION_ALLOWED != 0 {
        parts.push("transition allowed (a foot planted)".to_string());
    }
    if filter.forbid_flags & END_ZONE != 0 {
        parts.push("not in an end zone".to_string());
    }
    let legs = |bits: u32| -> String {
        (0..8)
            .filter(|l| bits >> l & 1 != 0)
            .map(|l| l.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let planted = |flags: u32| (flags >> PLANTED_SHIFT) & 0xff;
    if planted(filter.require_flags) != 0 {
        parts.push(format!(
            "legs {} planted",
            legs(planted(filter.require_flags))
        ));
    }
    if planted(filter.forbid_flags) != 0 {
        parts.push(format!(
            "legs {} in the air",
            legs(planted(filter.forbid_flags))
        ));
    }
    let late = (filter.forbid_flags >> LATE_SWING_SHIFT) & 0xff;
    if late != 0 {
        parts.push(format!(
            "legs {} not into the last third of a swing",
            legs(late)
        ));
    }
    let known = TRANSITION_ALLOWED | END_ZONE | 0xff << PLANTED_SHIFT;
    let known_forbid = known | 0xff << LATE_SWING_SHIFT;
    if filter.require_flags & !known != 0 {
        parts.push(format!("flags {:#x} set", filter.require_flags & !known));
    }
    if filter.forbid_flags & !known_forbid != 0 {
        parts.push(format!(
            "flags {:#x} clear",
            filter.forbid_flags & !known_forbid
        ));
    }
    if filter.require_tags != 0 {
        parts.push(format!("tags {:#x} required", filter.require_tags));
    }
    if filter.forbid_tags != 0 {
        parts.push(format!("tags {:#x} forbidden", filter.forbid_tags));
    }
    if filter.stop_distance.start.is_finite() || filter.stop_distance.end.is_finite() {
        parts.push(format!(
            "stop distance {:.2}..{:.2} m",
            filter.stop_distance.start, filter.stop_distance.end
        ));
    }
    if filter.speed.start.is_finite() || filter.speed.end.is_finite() {
        parts.push(format!(
            "speed {:.2}..{:.2} m/s",
            filter.speed.start, filter.speed.end
        ));
    }
    if filter.exclude.iter().any(|r| !r.is_empty()) {
        parts.push("frames near the playing one excluded".to_string());
    }
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join("; ")
    }
}

/// Weighted squared distance of `frame` from `query` over dimensions `dims`.
fn cost(
    lib: &LocomotionData,
    query: &[f32],
    m: &[f32],
    frame: usize,
    dims: std::ops::Range<usize>,
) -> f32 {
    let features = lib.db.features();
    dims.map(|d| {
        let x = features.get(frame, d) - query[d];
        m[d] * x * x
    })
    .sum()
}

/// The per-group costs of `chosen` and `playing`.
pub(super) fn group_costs(
    lib: &LocomotionData,
    query: &[f32],
    m: &[f32],
    chosen: Option<u32>,
    playing: u32,
) -> Vec<GroupCost> {
    lib.db
        .schema()
        .groups
        .iter()
        .map(|g| GroupCost {
            group: g.name.clone(),
            chosen: chosen.map_or(f32::NAN, |f| {
                cost(lib, query, m, f as usize, g.start..g.end)
            }),
            playing: cost(lib, query, m, playing as usize, g.start..g.end),
        })
        .collect()
}

/// The cheapest frames `filter` admits, by a reference scan of every frame scored as the
/// search scores them (`transition_cost` added to every frame but `playing`), at most one
/// per 10-frame stretch of a clip.
pub(super) fn candidates(
    lib: &LocomotionData,
    query: &[f32],
    m: &[f32],
    filter: &Filter,
    playing: u32,
    transition_cost: f32,
) -> Vec<(u32, f32)> {
    let db = &lib.db;
    let mut all: Vec<(u32, f32)> = (0..db.frames())
        .filter(|&f| filter.admits(db, f))
        .map(|f| {
            let extra = if f as u32 == playing {
                0.0
            } else {
                transition_cost
            };
            (f as u32, cost(lib, query, m, f, 0..lib.dims) + extra)
        })
        .filter(|c| c.1.is_finite())
        .collect();
    all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let mut out: Vec<(u32, f32)> = Vec::with_capacity(RUNNERS_UP);
    for c in all {
        let near = out.iter().any(|o| {
            o.0.abs_diff(c.0) <= 10
                && db.clip_of_frame(o.0 as usize).map(|x| x.0)
                    == db.clip_of_frame(c.0 as usize).map(|x| x.0)
        });
        if !near {
            out.push(c);
            if out.len() == RUNNERS_UP {
                break;
            }
        }
    }
    out
}
