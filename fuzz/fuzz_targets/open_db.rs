//! Fuzzes the `.ffdb` reader with arbitrary bytes: `Database::from_bytes` must return `Ok`
//! or `Err`, never panic, and whatever it opens must survive `verify` and every typed view
//! (all of which were validated at open, so none may panic either).
//!
//! The header and the section table are checksummed, so a random change to them is almost
//! always refused at the first checksum and the fuzzer would never reach the count, bounds
//! and schema checks behind it. Every input is therefore tried twice: as given, and with the
//! header's file length, table checksum and header checksum recomputed.

#![no_main]

use std::hint::black_box;

use footfall::db::Database;
use footfall::db::format::{RootColumn, TrajectoryColumn};
use footfall::search::index::BoxSet;
use footfall::search::{Budget, Filter, Kernel, Query, Scratch, brute_force, search};
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;
use common::with_checksums_fixed;

fuzz_target!(|data: &[u8]| {
    exercise(data);
    if let Some(fixed) = with_checksums_fixed(data) {
        exercise(&fixed);
    }
});

/// Opens `data` and, when that works, checks it and touches every view.
fn exercise(data: &[u8]) {
    let Ok(db) = Database::from_bytes(data) else {
        return;
    };
    let _ = black_box(db.verify());

    let frames = db.frames();
    let padded = db.padded_frames();
    let dims = db.dims();
    let legs = db.legs();
    assert!(frames > 0 && frames <= padded && padded.is_multiple_of(16));
    assert_eq!(db.byte_len(), data.len());
    assert_eq!(db.schema().columns.len(), dims);
    assert_eq!(db.schema().legs.len(), legs);

    let mut acc = 0.0f32;
    let mut bits = 0u64;
    let mut sum = |v: &[f32]| acc += v.iter().fold(0.0, |a, &x| a + x);

    // The search index: every view, every level's boxes and summaries, and a search (the
    // slot maps, summaries and boxes are the file's, whatever they hold).
    let index = db.index();
    let mut extra = 0.0f32;
    assert_eq!(index.features().len(), dims * padded);
    sum(index.features());
    for f in [0, frames - 1, frames, usize::MAX] {
        for d in [0, dims - 1, dims] {
            extra += db.feature(f, d);
        }
    }
    assert_eq!(index.slot_frame().len(), padded);
    assert_eq!(index.frame_slot().len(), padded);
    sum(index.stop());
    sum(index.speed());
    bits ^= index.flags().iter().fold(0, |a, &x| a ^ x as u64);
    bits ^= index.tags().iter().fold(0, |a, &x| a ^ x);
    let mut sets = vec![BoxSet::Original];
    if let Some(p) = index.pca() {
        sets.push(BoxSet::Principal);
        sets.extend((0..p.conditions().count()).map(BoxSet::Conditioned));
    }
    for level in 0..index.levels() {
        assert_eq!(index.summaries(level).len(), index.nodes(level));
        for &set in &sets {
            let b = index.boxes(set, level);
            assert_eq!(b.lo.len(), b.hi.len());
            extra += b.lo.iter().map(|h| f32::from(*h)).sum::<f32>();
        }
    }
    let query = vec![0.25f32; dims];
    bits ^= index.locality_key(&query) as u64;
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let mut scratch = Scratch::new(dims);
    for current in [None, Some(0), Some(frames as u32 - 1)] {
        let q = Query::new(&query, &m, &filter).with_current(current);
        let a = search(&db, Kernel::Scalar, &q, &mut scratch, Budget::Blocks(10_000));
        let b = brute_force(&db, Kernel::Scalar, &q, &mut scratch);
        black_box((a, b));
    }
    black_box(extra);
    assert_eq!(db.frame_flags().len(), padded);
    bits ^= db.frame_flags().iter().fold(0, |a, &x| a ^ x as u64);
    assert_eq!(db.frame_tags().len(), padded);
    bits ^= db.frame_tags().iter().fold(0, |a, &x| a ^ x);
    assert_eq!(db.stop_distance().len(), padded);
    sum(db.stop_distance());
    assert_eq!(db.speed().len(), padded);
    sum(db.speed());
    for c in RootColumn::ALL {
        assert_eq!(db.root_column(c).len(), padded);
        sum(db.root_column(c));
    }
    for leg in 0..legs {
        for c in TrajectoryColumn::ALL {
            assert_eq!(db.trajectory_column(c, leg).len(), padded);
            sum(db.trajectory_column(c, leg));
        }
        assert_eq!(db.trajectory_strides(leg).len(), padded);
        bits ^= db
            .trajectory_strides(leg)
            .iter()
            .fold(0, |a, &x| a ^ x as u64);
        assert_eq!(db.trajectory_flags(leg).len(), padded);
        bits ^= db
            .trajectory_flags(leg)
            .iter()
            .fold(0, |a, &x| a ^ x as u64);
    }

    let clips = db.clips();
    assert_eq!(clips.len(), db.clip_count());
    assert_eq!(db.strides().len(), strides_of(&db));
    for s in db.strides() {
        bits ^= s.foot.get() as u64 ^ s.start.get() as u64;
        acc += s.length.get();
    }

    for f in [0, 1, frames / 2, frames - 1]
        .into_iter()
        .filter(|&f| f < frames)
    {
        let (c, local) = db
            .clip_of_frame(f)
            .unwrap_or_else(|| panic!("frame {f} of {frames} has no clip"));
        let clip = &clips[c];
        assert_eq!(clip.first_frame.get() as usize + local, f);
        assert!(local < clip.frames.get() as usize);
    }
    for f in [frames, padded, usize::MAX] {
        assert!(
            db.clip_of_frame(f).is_none(),
            "frame {f} of {frames} has a clip"
        );
    }

    let mut rotations = Vec::new();
    let mut translations = Vec::new();
    for (i, clip) in clips.iter().enumerate() {
        let joints = db.schema().skeletons[clip.skeleton.get() as usize]
            .joints
            .len();
        rotations.clear();
        rotations.resize(joints, glam::Quat::IDENTITY);
        translations.clear();
        translations.resize(joints, glam::Vec3::ZERO);
        let n = clip.frames.get() as usize;
        for f in [0, n - 1] {
            db.pose(i, f, &mut rotations, &mut translations)
                .unwrap_or_else(|e| panic!("pose of frame {f} of clip {i}: {e}"));
            for (r, t) in rotations.iter().zip(&translations) {
                acc += r.w + t.x;
            }
        }
        assert!(db.pose(i, n, &mut rotations, &mut translations).is_err());
    }
    assert!(
        db.pose(clips.len(), 0, &mut rotations, &mut translations)
            .is_err()
    );
    black_box((acc, bits));
}

/// The stride count the clip records add up to (open checked it against the header).
fn strides_of(db: &Database) -> usize {
    db.clips().iter().map(|c| c.strides.get() as usize).sum()
}
