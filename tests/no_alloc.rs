//! Runtime code does not allocate per query or per frame: a counting allocator watches
//! searches, batches and crowd frames after warm-up.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::search::{
    Budget, Filter, Kernel, Query, Request, Scratch, SearchResult, Searcher, brute_force, search,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
/// The counter is global: the tests take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.load(Ordering::Relaxed)
}

#[test]
fn searches_and_batches_do_not_allocate_per_query() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let inputs: Vec<PathBuf> = ["walk", "run", "turn_right_90", "start_stop"]
        .iter()
        .map(|n| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("data/synth/{n}.bvh")))
        .collect();
    let (bytes, _) = bake_to_bytes(&inputs, &BakeConfig::default(), &|| {}).unwrap();
    let db = std::sync::Arc::new(Database::from_bytes(&bytes).unwrap());
    let dims = db.dims();
    let m = db.schema().default_multipliers();
    let filter = Filter::transitions();
    let queries: Vec<Vec<f32>> = (0..1000)
        .map(|i| {
            (0..dims)
                .map(|d| db.feature((i * 37) % db.frames(), d) + 0.01)
                .collect()
        })
        .collect();
    let query = |i: usize| {
        Query::new(&queries[i], &m, &filter)
            .with_current(Some((i % db.frames()) as u32))
            .with_transition_cost(0.1)
    };
    let mut s = Scratch::new(dims);
    // Warm up, then count.
    let _ = search(&db, Kernel::best(), &query(0), &mut s, Budget::Unlimited);
    let before = allocations();
    for i in 0..1000 {
        std::hint::black_box(search(
            &db,
            Kernel::best(),
            &query(i),
            &mut s,
            Budget::Unlimited,
        ));
        std::hint::black_box(brute_force(&db, Kernel::best(), &query(i), &mut s));
    }
    assert_eq!(allocations() - before, 0, "single searches allocate");

    // Batches: whatever the pool does, it does not grow with the number of requests.
    let searcher = Searcher::new(2, dims, 1000).unwrap();
    let requests: Vec<Request> = (0..1000)
        .map(|i| Request {
            query: query(i),
            forced: i % 3 == 0,
            waited: 0,
        })
        .collect();
    let mut results = vec![SearchResult::Deferred; 1000];
    for n in [10, 1000] {
        searcher.search_batch(&db, &requests[..n], &mut results[..n], Budget::Unlimited);
    }
    let mut per_batch = |n: usize| {
        let before = allocations();
        for _ in 0..5 {
            searcher.search_batch(&db, &requests[..n], &mut results[..n], Budget::Blocks(5000));
        }
        (allocations() - before) / 5
    };
    let small = per_batch(10);
    let large = per_batch(1000);
    println!("allocations per batch: {small} for 10 requests, {large} for 1000");
    assert!(
        large <= small + 8,
        "batch allocations grow with requests: {small} vs {large}"
    );
}

#[test]
fn crowd_frames_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use footfall::runtime::ground::FlatGround;
    use footfall::runtime::locomotion::{Crowd, Facing, Goal, LocomotionData, Settings};
    use footfall::runtime::route::Route;
    use glam::Vec3;
    let inputs: Vec<PathBuf> = ["walk", "run", "turn_right_90", "start_stop", "walk_slow"]
        .iter()
        .map(|n| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("data/synth/{n}.bvh")))
        .collect();
    let (bytes, _) = bake_to_bytes(&inputs, &BakeConfig::default(), &|| {}).unwrap();
    let db = std::sync::Arc::new(Database::from_bytes(&bytes).unwrap());
    for threads in [1, 2] {
        let lib = LocomotionData::new(db.clone()).unwrap();
        let mut crowd = Crowd::new(lib, Settings::default(), threads, 64).unwrap();
        for i in 0..64 {
            let x = (i % 8) as f32 * 2.0;
            let z = (i / 8) as f32 * 2.0;
            crowd
                .spawn(Goal {
                    path: Route::polyline(&[
                        Vec3::new(x, 0.0, z),
                        Vec3::new(x + 3.0, 0.0, z + 8.0),
                        Vec3::new(x - 2.0, 0.0, z + 14.0),
                    ])
                    .unwrap(),
                    facing: Facing::Path,
                    speed: 1.2,
                    stop_at_end: true,
                })
                .unwrap();
        }
        let ground = FlatGround { height: 0.0 };
        // One character is steered by a stick turning in a circle: its path is rebuilt
        // every frame in the storage it has.
        let player = crowd.ids()[0];
        let stick = |frame: usize| {
            let a = frame as f32 * 0.02;
            footfall::runtime::locomotion::Stick {
                velocity: Vec3::new(a.sin(), 0.0, a.cos()) * 1.3,
                facing: None,
            }
        };
        for frame in 0..30 {
            crowd.steer(player, stick(frame), 1.0 / 60.0).unwrap();
            crowd.update(1.0 / 60.0, &ground, Budget::Unlimited);
        }
        let before = allocations();
        let mut searches = 0;
        for frame in 30..330 {
            crowd.steer(player, stick(frame), 1.0 / 60.0).unwrap();
            searches += crowd
                .update(1.0 / 60.0, &ground, Budget::Unlimited)
                .requests;
        }
        let n = allocations() - before;
        assert!(searches > 100, "searches ran: {searches}");
        // The only allocations left are rayon's: handing a job to the pool from outside
        // pushes it on the pool's injector queue, which takes a new 63-slot block now and
        // then (three hand-offs per frame). footfall itself allocates nothing per frame.
        assert!(n <= 15, "{threads} threads: {n} allocations in 300 frames");
        println!("{threads} threads: {n} allocations in 300 frames (rayon's job queue)");
    }
}
