//! Foot-plant detection from the footbase: height and horizontal speed with hysteresis,
//! touch-downs shorter than the speed's window, an optional majority filter, minimum
//! durations and gap filling.
//!
//! All thresholds are given for a human leg (0.87 m hip to ankle) and scaled by the leg's
//! own length; speed thresholds also grow with the body's speed (a fraction of it), so
//! fast gaits with brief, rolling contacts are found; all windows are in seconds, so the same settings serve a dog and a human
//! at 30, 60, 100 or 120 fps. Heights are measured above the *local floor*, the lowest
//! footbase within ±0.3 s, so plants on steps and obstacles count as plants.

use glam::Vec3;

use super::footbase::FootbaseTrack;

/// Reference leg length the default thresholds are given for, metres.
pub const REFERENCE_LEG_LENGTH: f32 = 0.87;

/// Settings of plant detection (human-scale values; scaled by leg length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOptions {
    /// Enter contact below this height above the local floor, metres.
    pub height_on: f32,
    /// Leave contact above this height.
    pub height_off: f32,
    /// Enter contact below this footbase speed, m/s.
    pub speed_on: f32,
    /// Leave contact above this speed.
    pub speed_off: f32,
    /// Also enter contact below this fraction of the body's speed (fast gaits: a galloping
    /// dog's paw rolls over the ground at a fraction of a metre per second).
    pub relative_speed_on: f32,
    /// Also stay in contact below this fraction of the body's speed.
    pub relative_speed_off: f32,
    /// Half-width of the local-floor window, seconds.
    pub floor_window: f32,
    /// Majority filter width, seconds; 0 (the default) leaves it out: hysteresis, gap
    /// filling and the minimum duration already remove flicker, and a window wider than a
    /// gallop's contacts (three frames at 60 fps) erases them.
    pub majority_window: f32,
    /// Shortest plant kept, seconds (two frames at 60 fps, one at 30).
    pub min_duration: f32,
    /// Longest gap inside a plant that is filled, seconds.
    pub max_gap: f32,
}

impl Default for ContactOptions {
    fn default() -> Self {
        ContactOptions {
            height_on: 0.03,
            height_off: 0.05,
            speed_on: 0.3,
            speed_off: 0.5,
            relative_speed_on: 0.15,
            relative_speed_off: 0.25,
            floor_window: 0.3,
            majority_window: 0.0,
            min_duration: 0.03,
            max_gap: 0.05,
        }
    }
}

/// One detected plant of one foot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// First frame in contact (strike).
    pub start: usize,
    /// Last frame in contact (off).
    pub end: usize,
    /// The stance frame: flattest, near the middle.
    pub stance: usize,
    /// First frame with heel and toe both down (land), or the stance frame.
    pub land: usize,
    /// First frame after the last one with both down (heel lift), or the stance frame.
    pub lift: usize,
    /// Footbase at the stance frame.
    pub position: Vec3,
    /// Footbase yaw at the stance frame.
    pub yaw: f32,
}

fn window(fps: f32, seconds: f32) -> usize {
    (seconds * fps).round().max(0.0) as usize
}

/// Lowest value within ±`radius` samples.
fn rolling_min(x: &[f32], radius: usize) -> Vec<f32> {
    (0..x.len())
        .map(|i| {
            x[i.saturating_sub(radius)..(i + radius + 1).min(x.len())]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min)
        })
        .collect()
}

/// Detects the plants of one foot. `leg_length` (hip to ankle) scales the thresholds;
/// `body_speed` is the root's speed per frame (m/s).
pub fn detect_plants(
    track: &FootbaseTrack,
    body_speed: &[f32],
    fps: f32,
    leg_length: f32,
    options: &ContactOptions,
) -> Vec<Plant> {
    let n = track.frames();
    if n == 0 {
        return Vec::new();
    }
    let s = (leg_length / REFERENCE_LEG_LENGTH).max(0.05);
    let (h_on, h_off) = (options.height_on * s, options.height_off * s);
    let (v_on, v_off) = (options.speed_on * s, options.speed_off * s);

    let heights: Vec<f32> = track.position.iter().map(|p| p.y).collect();
    let floor = rolling_min(&heights, window(fps, options.floor_window).max(1));
    let above = |f: usize, y: f32| y - floor[f];
    // Footbase speed (3D: a foot coming down is not planted yet) by central differences over
    // about 25 ms (one frame at 30-60 fps).
    let k = ((0.025 * fps).floor() as usize).max(1);
    let speed: Vec<f32> = (0..n)
        .map(|f| {
            let (a, b) = (f.saturating_sub(k), (f + k).min(n - 1));
            if a == b {
                return 0.0;
            }
            (track.position[b] - track.position[a]).length() * fps / (b - a) as f32
        })
        .collect();

    // Hysteresis.
    let mut contact = vec![false; n];
    let mut state = false;
    for f in 0..n {
        let h = above(f, heights[f]);
        let body = body_speed.get(f).copied().unwrap_or(0.0);
        state = if state {
            h < h_off && speed[f] < v_off.max(options.relative_speed_off * body)
        } else {
            h < h_on && speed[f] < v_on.max(options.relative_speed_on * body)
        };
        contact[f] = state;
    }
    // Touch-downs away from any contact: the foot's lowest frame, on the floor, not moving
    // over it. A contact shorter than the speed's window (a run's one key of 24 on the
    // ground) has a high 3D speed at its frame, from the coming down and lifting off around
    // it, so the hysteresis misses it.
    let flat_speed = |a: usize, b: usize| {
        let d = track.position[b] - track.position[a];
        Vec3::new(d.x, 0.0, d.z).length() * fps
    };
    let clear = window(fps, options.max_gap) + 1;
    let touched: Vec<bool> = (0..n)
        .map(|f| {
            let body = body_speed.get(f).copied().unwrap_or(0.0);
            f > 0
                && f + 1 < n
                && heights[f] <= heights[f - 1]
                && heights[f] <= heights[f + 1]
                && above(f, heights[f]) < h_on
                && flat_speed(f - 1, f).min(flat_speed(f, f + 1))
                    < v_on.max(options.relative_speed_on * body)
                && !contact[f.saturating_sub(clear)..(f + clear + 1).min(n)].contains(&true)
        })
        .collect();
    for (c, &t) in contact.iter_mut().zip(&touched) {
        *c |= t;
    }
    // Majority filter over an odd window, shrunk symmetrically at the clip ends.
    let half = window(fps, options.majority_window) / 2;
    if half > 0 {
        let c = contact.clone();
        for (f, out) in contact.iter_mut().enumerate() {
            let h = half.min(f).min(n - 1 - f);
            let w = &c[f - h..=f + h];
            *out = 2 * w.iter().filter(|&&x| x).count() > w.len();
        }
    }
    // Intervals; fill short gaps; drop short plants.
    let mut intervals: Vec<(usize, usize)> = Vec::new();
    let mut f = 0;
    while f < n {
        if contact[f] {
            let start = f;
            while f + 1 < n && contact[f + 1] {
                f += 1;
            }
            intervals.push((start, f));
        }
        f += 1;
    }
    let max_gap = window(fps, options.max_gap);
    let mut merged: Vec<(usize, usize)> = Vec::new();
    for iv in intervals {
        match merged.last_mut() {
            Some(last) if iv.0 - last.1 - 1 <= max_gap => last.1 = iv.1,
            _ => merged.push(iv),
        }
    }
    let min_len = window(fps, options.min_duration).max(1);
    // (A touch-down is as short as the foot was on the ground: one frame at any rate.)
    merged.retain(|&(a, b)| {
        b - a + 1 >= min_len || a == 0 || b == n - 1 || touched[a..=b].contains(&true)
    });

    merged
        .into_iter()
        .map(|(start, end)| {
            let heel_down = |f: usize| above(f, track.heel_height[f]) < h_on;
            let toe_down = |f: usize| above(f, track.toe_height[f]) < h_on;
            let mid = 0.5 * (start + end) as f32;
            let half_len = (0.5 * (end - start) as f32).max(1.0);
            let stance = (start..=end)
                .min_by(|&a, &b| {
                    let score = |f: usize| {
                        above(f, track.heel_height[f]).max(above(f, track.toe_height[f]))
                            + 0.1 * h_on * (f as f32 - mid).abs() / half_len
                    };
                    score(a).total_cmp(&score(b))
                })
                .unwrap_or(start);
            let both = |f: usize| heel_down(f) && toe_down(f);
            let land = (start..=end).find(|&f| both(f)).unwrap_or(stance);
            let lift = (start..=end)
                .rev()
                .find(|&f| both(f))
                .map(|f| (f + 1).min(end))
                .unwrap_or(stance);
            Plant {
                start,
                end,
                stance,
                land,
                lift,
                position: track.position[stance],
                yaw: track.yaw[stance],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A footbase track through `position` (heel and toe at the footbase's height).
    fn track(position: Vec<Vec3>) -> FootbaseTrack {
        let n = position.len();
        FootbaseTrack {
            heel_height: position.iter().map(|p| p.y).collect(),
            toe_height: position.iter().map(|p| p.y).collect(),
            yaw: vec![0.0; n],
            balance: vec![0.5; n],
            swing_point: position.clone(),
            position,
        }
    }

    /// A foot at `fps`: coming down at 1.2 m/s, on the floor for one key at `touch`,
    /// lifting off at 6 m/s, moving over the ground at `ground_speed` m/s.
    fn one_key_touch_at(fps: f32, touch: usize, ground_speed: f32) -> FootbaseTrack {
        let n = fps as usize;
        track(
            (0..n)
                .map(|f| {
                    let t = (f as f32 - touch as f32) / fps;
                    let y = if t < 0.0 { -1.2 * t } else { 6.0 * t };
                    Vec3::new(0.0, y, ground_speed * t)
                })
                .collect(),
        )
    }

    fn one_key_touch(touch: usize, ground_speed: f32) -> FootbaseTrack {
        one_key_touch_at(24.0, touch, ground_speed)
    }

    /// The plants of a human leg's `track` at `fps`, the body moving at `body` m/s.
    fn plants(track: &FootbaseTrack, fps: f32, body: f32) -> Vec<Plant> {
        let body = vec![body; track.frames()];
        detect_plants(track, &body, fps, 0.87, &Default::default())
    }

    #[test]
    fn a_touch_down_of_one_frame_is_a_plant_at_60_fps_too() {
        // (Shorter than the shortest plant kept, two frames at 60 fps.) At 60 fps the
        // coming down and lifting off are 2 cm and 10 cm a frame.
        let plants = plants(&one_key_touch_at(60.0, 30, 0.1), 60.0, 6.0);
        assert_eq!(plants.len(), 1, "{plants:?}");
        assert_eq!((plants[0].start, plants[0].end), (30, 30));
    }

    #[test]
    fn a_touch_down_of_one_key_is_a_plant() {
        let plants = plants(&one_key_touch(11, 0.1), 24.0, 6.0);
        assert_eq!(plants.len(), 1, "{plants:?}");
        assert_eq!((plants[0].start, plants[0].end), (11, 11));
    }

    #[test]
    fn a_swing_brushing_the_floor_is_not_a_plant() {
        // The foot passes the floor at twice the body's speed.
        let plants = plants(&one_key_touch(11, 12.0), 24.0, 6.0);
        assert!(plants.is_empty(), "{plants:?}");
    }

    #[test]
    fn a_touch_down_next_to_a_contact_leaves_the_contact_as_it_was() {
        // A 60 fps foot coming down fast and resting: its strike stays where the
        // hysteresis put it.
        let n = 30;
        let track = track(
            (0..n)
                .map(|f| Vec3::new(0.0, if f < 10 { 0.5 - 0.05 * f as f32 } else { 0.0 }, 0.0))
                .collect(),
        );
        let plants = plants(&track, 60.0, 1.0);
        assert_eq!(plants.len(), 1, "{plants:?}");
        assert_eq!((plants[0].start, plants[0].end), (11, 29));
    }
}
