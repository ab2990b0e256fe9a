//! A frame through the C ABI allocates nothing once warm: update, ids, character state,
//! pose, feet, events and an error answered, watched by a counting allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use footfall_capi::*;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_frame_through_the_c_abi_does_not_allocate() {
    let synth = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/synth");
    let inputs: Vec<PathBuf> = ["walk", "run", "turn_right_90", "start_stop"]
        .iter()
        .map(|n| synth.join(format!("{n}.bvh")))
        .collect();
    let config = footfall::offline::bake::BakeConfig::default();
    let (bytes, _) = footfall::offline::bake::bake_to_bytes(&inputs, &config, &|| {}).unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("capi");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("no_alloc.ffdb");
    std::fs::write(&path, bytes).unwrap();
    let c_path = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: every pointer passed is null or points at a live local of the right size; the
    // handles are used by this thread only and freed once.
    unsafe {
        let mut db = std::ptr::null_mut();
        assert_eq!(
            ff_database_open(c_path.as_ptr(), 1, &mut db),
            FfStatus::FfOk
        );
        let mut info = FfDatabaseInfo::default();
        assert_eq!(ff_database_info(db, &mut info), FfStatus::FfOk);
        let mut crowd = std::ptr::null_mut();
        assert_eq!(
            ff_crowd_new(db, std::ptr::null(), 2, 64, &mut crowd),
            FfStatus::FfOk
        );
        let mut ids = [0u32; 64];
        for (i, id) in ids.iter_mut().enumerate() {
            let x = (i % 8) as f32 * 2.0;
            let z = (i / 8) as f32 * 2.0;
            let points = [x, 0.0, z, x + 3.0, 0.0, z + 8.0, x - 2.0, 0.0, z + 14.0];
            let goal = FfGoal {
                points: points.as_ptr(),
                point_count: 3,
                spline_spacing: 0.0,
                facing: if i % 5 == 0 {
                    FF_FACING_TARGET
                } else {
                    FF_FACING_PATH
                },
                facing_target: [0.0, 0.0, 10.0],
                facing_angle: 0.0,
                speed: 1.0 + (i % 3) as f32 * 0.4,
                stop_at_end: (i % 2) as u8,
            };
            assert_eq!(ff_crowd_spawn(crowd, &goal, id), FfStatus::FfOk);
        }
        let n = info.max_joints as usize;
        let (mut rot, mut pos) = (vec![0.0f32; 4 * n], vec![0.0f32; 3 * n]);
        let mut feet = [FfFoot::default(); 8];
        let mut events = vec![FfFootstepEvent::default(); 256];
        let ground = FfGround {
            flat_height: 0.0,
            raycast: None,
            user: std::ptr::null_mut(),
        };
        let mut frame = || {
            let mut stats = FfFrameStats::default();
            assert_eq!(
                ff_crowd_update(
                    crowd,
                    1.0 / 60.0,
                    &ground,
                    FF_BUDGET_UNLIMITED,
                    0,
                    &mut stats
                ),
                FfStatus::FfOk
            );
            let mut count = 0;
            assert_eq!(
                ff_crowd_ids(crowd, ids.as_mut_ptr(), 64, &mut count),
                FfStatus::FfOk
            );
            for &id in &ids[..count] {
                let mut state = FfCharacterState::default();
                assert_eq!(ff_crowd_character(crowd, id, &mut state), FfStatus::FfOk);
                let mut joints = 0;
                for space in [FF_POSE_LOCAL, FF_POSE_MODEL] {
                    let (r, p) = (rot.as_mut_ptr(), pos.as_mut_ptr());
                    let status = ff_crowd_pose(crowd, id, space, r, p, n, &mut joints);
                    assert_eq!(status, FfStatus::FfOk);
                }
                let mut legs = 0;
                let status = ff_crowd_feet(crowd, id, feet.as_mut_ptr(), 8, &mut legs);
                assert_eq!(status, FfStatus::FfOk);
            }
            let status = ff_crowd_events(crowd, events.as_mut_ptr(), 256, &mut count);
            assert_eq!(status, FfStatus::FfOk);
            // An error answered is no allocation either (the message's storage is kept).
            let _ = ff_crowd_remove(crowd, 9999);
        };
        for _ in 0..60 {
            frame();
        }
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..300 {
            frame();
        }
        let n = ALLOCATIONS.load(Ordering::Relaxed) - before;
        // As in the crate's own tests/no_alloc.rs, the only allocations left are rayon's:
        // handing a job to the crowd's pool pushes it on the pool's injector queue, which
        // takes a new 63-slot block now and then. The C ABI adds none.
        assert!(n <= 15, "{n} allocations in 300 frames");
        println!("{n} allocations in 300 frames (rayon's job queue)");
        ff_crowd_free(crowd);
        ff_database_free(db);
    }
}
