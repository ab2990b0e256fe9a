//! The C ABI of footfall's runtime: open a database, run crowds, read poses, feet and
//! footstep events. The header `include/footfall.h` is generated from this file by cbindgen
//! (`tests/header.rs` fails when it is stale; `FOOTFALL_BLESS=1` rewrites it).
//!
//! Conventions, for every function:
//! * The return value is an `FfStatus`; on anything but `FF_OK`, `ff_last_error` gives a
//!   message naming what was wrong. Outputs are written only on `FF_OK`, except the count a
//!   short buffer needs, written with `FF_BUFFER_TOO_SMALL`.
//! * No panic crosses the boundary: one is caught, reported as `FF_PANIC`, and poisons the
//!   crowd it happened in (every later call on it answers `FF_PANIC`; free it).
//! * Buffers are the caller's: each comes with its capacity in elements, aligned for its
//!   type; two output buffers of one call must not overlap. Nothing the library returns
//!   needs freeing except the handles, by their `_free` function.
//! * Units are metres, seconds and radians; Y is up; right-handed; yaw 0 faces +Z.
//!   Quaternions are `x, y, z, w`.
//! * Thread safety: an `FfDatabase` is immutable and may be used from any number of threads
//!   at once. An `FfCrowd` may move between threads but takes one call at a time: a call
//!   made while another is in progress on the same crowd (from another thread, or from a
//!   ground callback during its update) answers `FF_BUSY` and does nothing.
//!   `ff_last_error` is per thread. A ground callback is called during `ff_crowd_update`
//!   from the calling thread or the crowd's worker threads, several at once: it must be
//!   thread-safe, must not throw or `longjmp` out, and must not call into this crowd.

#![deny(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]

use std::cell::{RefCell, UnsafeCell};
use std::ffi::{CStr, c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use footfall::db::Database;
use footfall::runtime::ground::{FlatGround, Ground, Hit};
use footfall::runtime::locomotion::{
    CharacterId, Crowd, Facing, Goal, LocomotionData, Settings, Stick,
};
use footfall::runtime::route::Route;
use footfall::search::Budget;
use glam::{Quat, Vec3};

/// What a call did.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FfStatus {
    /// Done.
    FfOk = 0,
    /// An argument out of its documented range (a null pointer, a path that is not finite, a
    /// bad settings field...).
    FfInvalidArgument = 1,
    /// A file could not be read.
    FfIo = 2,
    /// The database file is not valid (damaged, truncated, another version) or not usable
    /// for locomotion.
    FfInvalidDatabase = 3,
    /// No character has this id (never spawned, or removed).
    FfUnknownCharacter = 4,
    /// A caller's buffer is too small; the count needed was written.
    FfBufferTooSmall = 5,
    /// A bug in footfall: a panic was caught; the crowd it happened in is poisoned.
    FfPanic = 6,
    /// The crowd is in another call (on another thread, or a ground callback calling back
    /// during its update): nothing was done.
    FfBusy = 7,
}

/// The version of this ABI: `ff_abi_version()` returns it; a header and a library that
/// disagree on it must not be used together.
pub const FF_ABI_VERSION: u32 = 1;

/// The most path points a goal takes.
pub const FF_MAX_PATH_POINTS: usize = 1 << 20;

/// A character's id: stable while others are spawned and removed.
pub type FfCharacterId = u32;

/// Facing modes of `FfGoal::facing`.
pub const FF_FACING_PATH: u32 = 0;
/// Face `FfGoal::facing_target` while moving along the path.
pub const FF_FACING_TARGET: u32 = 1;
/// Face along the path turned by `FfGoal::facing_angle` (pi: backwards).
pub const FF_FACING_PATH_OFFSET: u32 = 2;
/// Face the yaw `FfGoal::facing_angle` whichever way the path goes.
pub const FF_FACING_DIRECTION: u32 = 3;

/// Budget kinds of `ff_crowd_update`: every search runs to the end.
pub const FF_BUDGET_UNLIMITED: u32 = 0;
/// At most `amount` 16-frame blocks scored per frame (the same results every run on one
/// thread).
pub const FF_BUDGET_BLOCKS: u32 = 1;
/// Searches stop after `amount` microseconds per frame.
pub const FF_BUDGET_MICROSECONDS: u32 = 2;

/// A database opened for locomotion (opaque).
pub struct FfDatabase {
    data: Arc<LocomotionData>,
}

/// A crowd of characters on one database (opaque).
pub struct FfCrowd {
    /// A call holds the crowd.
    busy: AtomicBool,
    /// A panic happened inside a call.
    poisoned: AtomicBool,
    inner: UnsafeCell<CrowdInner>,
}

/// What a crowd handle holds.
struct CrowdInner {
    crowd: Crowd,
    rotations: Vec<Quat>,
    translations: Vec<Vec3>,
}

// SAFETY: `inner` is only reached through `with_crowd`, which first takes `busy` (an atomic
// compare-exchange), so at most one thread holds a reference to it at a time; what it holds
// is `Send`.
unsafe impl Sync for FfCrowd {}

// The handles cross threads: what they hold must allow it.
const _: fn() = || {
    fn send_sync<T: Send + Sync>() {}
    fn send<T: Send>() {}
    send_sync::<FfDatabase>();
    send::<CrowdInner>();
};

/// What a database holds.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfDatabaseInfo {
    /// Frames.
    pub frames: u64,
    /// Clips.
    pub clips: u32,
    /// Legs of every skeleton.
    pub legs: u32,
    /// Skeletons.
    pub skeletons: u32,
    /// The most joints of any skeleton: the size of a pose buffer that fits every character.
    pub max_joints: u32,
    /// Feature dimensions.
    pub dims: u32,
}

/// A character's goal: a path to follow and how.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FfGoal {
    /// `point_count` points, `x, y, z` each (heights are ignored: the ground says).
    pub points: *const f32,
    /// Points (at least 1).
    pub point_count: usize,
    /// Above 0: a Catmull-Rom spline through the points, sampled every this many metres;
    /// 0: the polyline itself.
    pub spline_spacing: f32,
    /// One of the `FF_FACING_*` modes.
    pub facing: u32,
    /// The point faced with `FF_FACING_TARGET`.
    pub facing_target: [f32; 3],
    /// The angle of `FF_FACING_PATH_OFFSET` and `FF_FACING_DIRECTION`, radians.
    pub facing_angle: f32,
    /// Desired speed, m/s.
    pub speed: f32,
    /// Non-zero: stop exactly at the path's end with a stopping clip.
    pub stop_at_end: u8,
}

/// A stick's input for `ff_crowd_steer`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfStick {
    /// Desired velocity on the ground, m/s (its length is the speed; zero stands).
    pub velocity: [f32; 3],
    /// Non-zero: face `facing_yaw`; zero: face the way it moves.
    pub has_facing: u8,
    /// Desired facing, radians about +Y.
    pub facing_yaw: f32,
}

/// A ground hit, written by the ground's `raycast` callback.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfHit {
    /// Ground height at the ray, metres.
    pub height: f32,
    /// Unit surface normal.
    pub normal: [f32; 3],
}

/// The type of `FfGround::raycast`, for engine code to declare its callback against.
pub type FfRaycastFn =
    unsafe extern "C" fn(user: *mut c_void, x: f32, z: f32, from: f32, hit: *mut FfHit) -> u8;

/// The ground the crowd walks on: `raycast` if not null, else flat at `flat_height`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FfGround {
    /// Height of flat ground (used when `raycast` is null).
    pub flat_height: f32,
    /// The engine's ray cast (an `FfRaycastFn`), or null: casts a ray straight down at
    /// (`x`, `z`) from height `from`, writes the first ground below into `hit` and returns
    /// non-zero, or returns 0 if there is none. Called during `ff_crowd_update` from the
    /// calling thread or the crowd's workers, several at once: thread-safe, no exceptions
    /// or `longjmp` out of it, no calls into this crowd.
    #[allow(clippy::type_complexity)]
    pub raycast: Option<
        unsafe extern "C" fn(user: *mut c_void, x: f32, z: f32, from: f32, hit: *mut FfHit) -> u8,
    >,
    /// Passed to `raycast` as is.
    pub user: *mut c_void,
}

/// What a frame did.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfFrameStats {
    /// Characters updated.
    pub characters: u32,
    /// Search requests made.
    pub requests: u32,
    /// Of which forced (a clip ending, a new path, a first frame, a long wait).
    pub forced: u32,
    /// Searched to the end.
    pub searched: u32,
    /// Cut short by the budget.
    pub approximate: u32,
    /// Deferred to the next frame.
    pub deferred: u32,
    /// Transitions started.
    pub transitions: u32,
    /// Searches that found no frame passing the filter.
    pub no_match: u32,
    /// Requests that had waited the longest allowed and ran outside the budget.
    pub overdue: u32,
    /// The longest any request had waited, frames.
    pub longest_wait: u32,
    /// 16-frame blocks scored.
    pub blocks: u64,
}

/// Where a character is and what it plays.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfCharacterState {
    /// Root position on the ground (world).
    pub position: [f32; 3],
    /// Heading, radians about +Y.
    pub yaw: f32,
    /// Distance travelled along the path, metres.
    pub path_distance: f32,
    /// Non-zero once it has stopped at its path's end.
    pub arrived: u8,
    /// Database frame playing.
    pub frame: u32,
    /// Skeleton (index into the database's skeletons) and its joint count.
    pub skeleton: u32,
    /// Joints of that skeleton.
    pub joints: u32,
    /// Transitions so far.
    pub transitions: u32,
}

/// One foot after IK.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfFoot {
    /// The footbase after IK (world) and its yaw.
    pub footbase: [f32; 3],
    /// Yaw of the footbase.
    pub footbase_yaw: f32,
    /// The IK target and its yaw.
    pub target: [f32; 3],
    /// Yaw of the target.
    pub target_yaw: f32,
    /// The predicted (or locked) next footstep and its yaw.
    pub next: [f32; 3],
    /// Yaw of the next footstep.
    pub next_yaw: f32,
    /// The ground normal under the next footstep.
    pub next_normal: [f32; 3],
    /// Heel sole point of the posed foot (world).
    pub heel: [f32; 3],
    /// Toe sole point of the posed foot (world).
    pub toe: [f32; 3],
    /// Non-zero if the foot rests on a footstep.
    pub planted: u8,
}

/// A foot landed this frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct FfFootstepEvent {
    /// Character.
    pub character: FfCharacterId,
    /// Leg.
    pub foot: u32,
    /// Where it landed (world).
    pub landed: [f32; 3],
    /// Where it was predicted to land when it lifted off (valid if `has_prediction`).
    pub predicted: [f32; 3],
    /// Non-zero if `predicted` is valid.
    pub has_prediction: u8,
    /// Non-zero if a transition happened between lift-off and landing.
    pub interrupted: u8,
    /// Non-zero for a corrective step (the foot stepped under the body).
    pub corrective: u8,
}

thread_local! {
    /// This thread's last error message, NUL-terminated (kept, not reallocated, so a call
    /// that succeeds allocates nothing to clear it).
    static LAST_ERROR: RefCell<Vec<u8>> = RefCell::new(vec![0]);
}

/// The message of this thread's last failed call (empty after a call that succeeded; not
/// changed by `ff_last_error`, `ff_version`, `ff_abi_version` and the `_free` functions).
/// The pointer stays valid until this thread's next call into footfall.
#[unsafe(no_mangle)]
pub extern "C" fn ff_last_error() -> *const c_char {
    LAST_ERROR
        .try_with(|e| e.borrow().as_ptr().cast())
        .unwrap_or(c"".as_ptr())
}

/// `FF_ABI_VERSION` of the library (compare with the header's).
#[unsafe(no_mangle)]
pub extern "C" fn ff_abi_version() -> u32 {
    FF_ABI_VERSION
}

/// The library's version, e.g. `"0.1.0"` (static).
#[unsafe(no_mangle)]
pub extern "C" fn ff_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// A failure: its status (its message is already in this thread's error buffer).
struct Fail(FfStatus);

/// Fails with `status`, writing `message` into this thread's error buffer (no allocation
/// once the buffer has grown: an error answered every frame costs nothing).
fn fail(status: FfStatus, message: std::fmt::Arguments) -> Fail {
    // (During thread teardown the buffer is gone: the status alone answers.)
    let _ = LAST_ERROR.try_with(|e| {
        let mut e = e.borrow_mut();
        e.clear();
        let _ = std::io::Write::write_fmt(&mut *e, message);
        for b in e.iter_mut().filter(|b| **b == 0) {
            *b = b' ';
        }
        e.push(0);
    });
    Fail(status)
}

impl From<footfall::Error> for Fail {
    fn from(e: footfall::Error) -> Fail {
        let status = match &e {
            footfall::Error::Io { .. } => FfStatus::FfIo,
            footfall::Error::Database(_) => FfStatus::FfInvalidDatabase,
            _ => FfStatus::FfInvalidArgument,
        };
        fail(status, format_args!("{e}"))
    }
}

fn invalid(message: impl std::fmt::Display) -> Fail {
    fail(FfStatus::FfInvalidArgument, format_args!("{message}"))
}

fn set_error(message: &str) {
    let _ = LAST_ERROR.try_with(|e| {
        let mut e = e.borrow_mut();
        e.clear();
        e.extend(message.bytes().map(|b| if b == 0 { b' ' } else { b }));
        e.push(0);
    });
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown".into());
    format!("internal error (a bug in footfall, please report it): {what}")
}

/// Runs `f`, catching a panic, and reports its outcome.
fn guard(f: impl FnOnce() -> Result<(), Fail>) -> FfStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_error("");
            FfStatus::FfOk
        }
        Ok(Err(Fail(status))) => status,
        Err(payload) => {
            set_error(&panic_message(payload.as_ref()));
            // Its drop could panic again, outside any catch: leak it (a bug path).
            std::mem::forget(payload);
            FfStatus::FfPanic
        }
    }
}

/// Runs `f` on a crowd: refuses a crowd already in a call (`FF_BUSY`) or poisoned, and
/// poisons it if `f` panics.
fn with_crowd(
    crowd: *mut FfCrowd,
    f: impl FnOnce(&mut CrowdInner) -> Result<(), Fail>,
) -> FfStatus {
    // SAFETY: the caller passes null or a pointer from `ff_crowd_new` not yet freed; only a
    // shared reference is made here (the handle is `Sync`).
    let Some(c) = (unsafe { crowd.cast_const().as_ref() }) else {
        set_error("the crowd is null");
        return FfStatus::FfInvalidArgument;
    };
    if c.poisoned.load(Ordering::Acquire) {
        set_error("the crowd is poisoned by an earlier internal error: free it");
        return FfStatus::FfPanic;
    }
    if c.busy
        .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        set_error(
            "the crowd is in another call (on another thread, or from a ground callback during its update)",
        );
        return FfStatus::FfBusy;
    }
    // SAFETY: `busy` was clear and this call set it: no other reference to `inner` exists
    // until it is cleared below.
    let inner = unsafe { &mut *c.inner.get() };
    let status = guard(|| f(inner));
    if status == FfStatus::FfPanic {
        c.poisoned.store(true, Ordering::Release);
    }
    c.busy.store(false, Ordering::Release);
    status
}

/// Writes `value` to `out`, or fails on a null or misaligned pointer.
fn put<T>(out: *mut T, value: T, what: &str) -> Result<(), Fail> {
    if out.is_null() || !out.is_aligned() {
        return Err(invalid(format_args!("{what} is null or misaligned")));
    }
    // SAFETY: not null, aligned, and the caller passes a pointer to writable memory for a
    // `T` (written, never read: it may be uninitialised).
    unsafe { out.write(value) };
    Ok(())
}

/// The caller's output buffer of `len` elements, written through its pointer (never made
/// a reference: it may be uninitialised, and may not alias the library's memory).
struct Out<T> {
    ptr: *mut T,
    len: usize,
}

impl<T> Out<T> {
    /// Element `i` := `value`.
    fn set(&self, i: usize, value: T) {
        assert!(i < self.len, "output index {i} past {}", self.len);
        // SAFETY: `i < len`, and `out` checked the pointer: not null, aligned, `len`
        // writable elements (the caller's contract).
        unsafe { self.ptr.add(i).write(value) };
    }
}

/// `ptr` as an output buffer of `len` elements (an empty one may be null).
fn out<T>(ptr: *mut T, len: usize, what: &str) -> Result<Out<T>, Fail> {
    if len > 0 && (ptr.is_null() || !ptr.is_aligned()) {
        return Err(invalid(format_args!("{what} is null or misaligned")));
    }
    Ok(Out { ptr, len })
}

/// Checks that `capacity` elements make room for `needed`: too few, the count needed goes
/// to `count` (`FF_BUFFER_TOO_SMALL`); a null or misaligned `count` is `FF_INVALID_ARGUMENT`.
/// The count is not written when there is room: the caller writes it once its buffers pass.
fn room(needed: usize, capacity: usize, count: *mut usize, what: &str) -> Result<(), Fail> {
    if count.is_null() || !count.is_aligned() {
        return Err(invalid("the count is null or misaligned"));
    }
    if capacity < needed {
        put(count, needed, "the count")?;
        return Err(fail(
            FfStatus::FfBufferTooSmall,
            format_args!("{what} needs room for {needed}, has {capacity}"),
        ));
    }
    Ok(())
}

/// Checks a buffer of `capacity` elements at `ptr` for `needed` ones ([`room`]); null or
/// misaligned, nothing is written (`FF_INVALID_ARGUMENT`); else the count is written and
/// the buffer returned.
fn fits<T>(
    needed: usize,
    capacity: usize,
    ptr: *mut T,
    count: *mut usize,
    what: &str,
) -> Result<Out<T>, Fail> {
    room(needed, capacity, count, what)?;
    let o = out(ptr, needed, what)?;
    put(count, needed, "the count")?;
    Ok(o)
}

fn database<'a>(db: *const FfDatabase) -> Result<&'a FfDatabase, Fail> {
    // SAFETY: the caller passes null or a pointer from `ff_database_open` not yet freed.
    unsafe { db.as_ref() }.ok_or_else(|| invalid("the database is null"))
}

fn unknown(id: FfCharacterId) -> Fail {
    fail(
        FfStatus::FfUnknownCharacter,
        format_args!("no character has id {id} (never spawned, or removed)"),
    )
}

/// Opens the database file at `path` (UTF-8, NUL-terminated) for locomotion: memory-maps it,
/// verifies its checksums if `verify` is non-zero (about 1 ms per 10 MB), builds its search
/// index and validates every value the frame loop reads. Writes the handle to `out`.
/// The file must not be modified while the database (or a crowd made from it) is alive:
/// replace it by writing a new file and renaming it over the old one. Thread-safe.
///
/// # Safety
/// `path` is null or a NUL-terminated string; `out` is null or writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_open(
    path: *const c_char,
    verify: u8,
    out: *mut *mut FfDatabase,
) -> FfStatus {
    guard(|| {
        if path.is_null() || out.is_null() {
            return Err(invalid("the path or the output is null"));
        }
        // SAFETY: not null, and the caller passes a NUL-terminated string.
        let path = unsafe { CStr::from_ptr(path) }
            .to_str()
            .map_err(|_| invalid("the path is not UTF-8"))?;
        let db = Database::open(path)?;
        open_for_locomotion(db, verify != 0, path, out)
    })
}

/// Verifies (if asked) and validates `db`, and writes its handle to `out`.
fn open_for_locomotion(
    db: Database,
    verify: bool,
    name: &str,
    out: *mut *mut FfDatabase,
) -> Result<(), Fail> {
    if verify {
        db.verify()?;
    }
    let data = LocomotionData::new(db).map_err(|e| match e {
        footfall::Error::InvalidArgument(m) => fail(
            FfStatus::FfInvalidDatabase,
            format_args!("{name}: not usable for locomotion: {m}"),
        ),
        other => other.into(),
    })?;
    let handle = Box::new(FfDatabase {
        data: Arc::new(data),
    });
    if out.is_null() || !out.is_aligned() {
        return Err(invalid("the output is null or misaligned"));
    }
    // SAFETY: checked, and the caller passes a writable pointer slot.
    unsafe { out.write(Box::into_raw(handle)) };
    Ok(())
}

/// Opens a database held in memory (`bytes`, `length` bytes: a pak file, an asset, a
/// download), copied, for locomotion, as `ff_database_open` does for a file. Thread-safe.
///
/// # Safety
/// `bytes` is null or `length` readable bytes; `out` is null or writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_open_memory(
    bytes: *const u8,
    length: usize,
    verify: u8,
    out: *mut *mut FfDatabase,
) -> FfStatus {
    guard(|| {
        if bytes.is_null() || out.is_null() {
            return Err(invalid("the bytes or the output is null"));
        }
        if length > isize::MAX as usize {
            return Err(invalid("the length is larger than any buffer"));
        }
        // SAFETY: not null, at most isize::MAX, and the caller passes `length` readable
        // bytes.
        let data = unsafe { std::slice::from_raw_parts(bytes, length) };
        let db = Database::from_bytes(data)?;
        open_for_locomotion(db, verify != 0, "the database in memory", out)
    })
}

/// Frees a database (null is ignored). Crowds made from it keep what they need: they may
/// outlive it.
///
/// # Safety
/// `db` is null or from `ff_database_open`, not yet freed, and (a call made during another answers FF_BUSY).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_free(db: *mut FfDatabase) {
    if !db.is_null() {
        // SAFETY: from `Box::into_raw` in `ff_database_open`, freed once (the contract). A
        // panic in a drop is caught rather than unwound into C.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(db) })));
    }
}

/// What the database holds. Thread-safe.
///
/// # Safety
/// `db` is null or a live database; `out` is null or writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_info(
    db: *const FfDatabase,
    out: *mut FfDatabaseInfo,
) -> FfStatus {
    guard(|| {
        let data = &database(db)?.data;
        let d = data.database();
        let info = FfDatabaseInfo {
            frames: d.frames() as u64,
            clips: d.clip_count() as u32,
            legs: d.legs() as u32,
            skeletons: d.schema().skeletons.len() as u32,
            max_joints: data.max_joints() as u32,
            dims: d.dims() as u32,
        };
        put(out, info, "the output")
    })
}

/// Skeleton `skeleton`'s joints, in the order of every pose buffer: each joint's parent
/// (-1 for a root) into `parents` and its rest offset from the parent (`x, y, z`, metres)
/// into `offsets` (3 floats per joint; may be null). Writes the joint count to `joints`
/// (also when the capacity, in joints, is too small). Thread-safe.
///
/// # Safety
/// `db` is null or a live database; the buffers hold `capacity` joints; `joints` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_skeleton(
    db: *const FfDatabase,
    skeleton: u32,
    parents: *mut i32,
    offsets: *mut f32,
    capacity: usize,
    joints: *mut usize,
) -> FfStatus {
    guard(|| {
        let d = database(db)?.data.database();
        let skeletons = &d.schema().skeletons;
        let s = skeletons.get(skeleton as usize).ok_or_else(|| {
            invalid(format_args!(
                "skeleton {skeleton} out of range (the database has {})",
                skeletons.len()
            ))
        })?;
        let n = s.joints.len();
        let offsets = if offsets.is_null() {
            None
        } else {
            Some(out(offsets, 3 * n, "offsets")?)
        };
        let parents = fits(n, capacity, parents, joints, "the skeleton buffer")?;
        for (i, j) in s.joints.iter().enumerate() {
            parents.set(i, j.parent.map_or(-1, |p| p as i32));
            if let Some(o) = &offsets {
                for (k, &v) in j.offset.iter().enumerate() {
                    o.set(3 * i + k, v);
                }
            }
        }
        Ok(())
    })
}

/// Joint `joint` of skeleton `skeleton`'s name, NUL-terminated, into `name` (`capacity`
/// bytes); writes its length without the NUL to `length` (also when `capacity` is too
/// small). Thread-safe.
///
/// # Safety
/// `db` is null or a live database; `name` holds `capacity` bytes; `length` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_database_joint_name(
    db: *const FfDatabase,
    skeleton: u32,
    joint: u32,
    name: *mut c_char,
    capacity: usize,
    length: *mut usize,
) -> FfStatus {
    guard(|| {
        let d = database(db)?.data.database();
        let j = d
            .schema()
            .skeletons
            .get(skeleton as usize)
            .and_then(|s| s.joints.get(joint as usize))
            .ok_or_else(|| invalid(format_args!("skeleton {skeleton} has no joint {joint}")))?;
        let bytes = j.name.as_bytes();
        if capacity < bytes.len() + 1 {
            put(length, bytes.len(), "the length")?;
            return Err(fail(
                FfStatus::FfBufferTooSmall,
                format_args!("the name needs {} bytes, has {capacity}", bytes.len() + 1),
            ));
        }
        let o = out(name.cast::<u8>(), bytes.len() + 1, "the name")?;
        put(length, bytes.len(), "the length")?;
        for (i, &b) in bytes.iter().chain(&[0]).enumerate() {
            o.set(i, b);
        }
        Ok(())
    })
}

/// A crowd on `db`, with `settings_json` (null for the defaults; otherwise a JSON object
/// with any subset of the `Settings` fields, as `footfall simulate --settings` takes),
/// `threads` worker threads (its own pool, 1 to 256) and room for `capacity` characters
/// before its arrays grow. Writes the handle to `out`.
///
/// # Safety
/// `db` is null or a live database; `settings_json` null or NUL-terminated; `out` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_new(
    db: *const FfDatabase,
    settings_json: *const c_char,
    threads: u32,
    capacity: u32,
    out: *mut *mut FfCrowd,
) -> FfStatus {
    guard(|| {
        let data = Arc::clone(&database(db)?.data);
        let settings = if settings_json.is_null() {
            Settings::default()
        } else {
            // SAFETY: not null, and the caller passes a NUL-terminated string.
            let text = unsafe { CStr::from_ptr(settings_json) }
                .to_str()
                .map_err(|_| invalid("the settings are not UTF-8"))?;
            serde_json::from_str(text).map_err(|e| invalid(format_args!("settings: {e}")))?
        };
        let max = data.max_joints();
        let crowd = Crowd::new(data, settings, threads as usize, capacity as usize)?;
        let handle = Box::new(FfCrowd {
            busy: AtomicBool::new(false),
            poisoned: AtomicBool::new(false),
            inner: UnsafeCell::new(CrowdInner {
                crowd,
                rotations: vec![Quat::IDENTITY; max],
                translations: vec![Vec3::ZERO; max],
            }),
        });
        put(out, Box::into_raw(handle), "the output")
    })
}

/// Frees a crowd (null is ignored; so is a crowd in a call, e.g. freed from its own ground
/// callback). Its worker threads are told to stop and finish on their own.
///
/// # Safety
/// `crowd` is null or from `ff_crowd_new`, not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_free(crowd: *mut FfCrowd) {
    // SAFETY: null or a live handle (the contract); only a shared reference to look at it.
    let Some(c) = (unsafe { crowd.cast_const().as_ref() }) else {
        return;
    };
    // A crowd in a call (freed from its own ground callback) is left alone, not freed
    // under the call.
    if c.busy
        .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return;
    }
    // SAFETY: from `Box::into_raw` in `ff_crowd_new`, freed once (the contract), and no
    // call holds it. A panic in a drop is caught rather than unwound into C.
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(crowd) })));
}

fn vec3(v: [f32; 3]) -> Vec3 {
    Vec3::from_array(v)
}

fn goal_from(goal: *const FfGoal) -> Result<Goal, Fail> {
    // SAFETY: the caller passes null or a readable `FfGoal`.
    let g = unsafe { goal.as_ref() }.ok_or_else(|| invalid("the goal is null"))?;
    if g.points.is_null() || !g.points.is_aligned() || g.point_count == 0 {
        return Err(invalid(
            "a goal needs at least one path point (aligned floats)",
        ));
    }
    if g.point_count > FF_MAX_PATH_POINTS {
        return Err(invalid(format_args!(
            "a goal takes at most {FF_MAX_PATH_POINTS} path points, got {}",
            g.point_count
        )));
    }
    // SAFETY: not null, aligned, and the caller passes `point_count` points of 3 floats
    // (at most FF_MAX_PATH_POINTS: the length cannot overflow).
    let floats = unsafe { std::slice::from_raw_parts(g.points, 3 * g.point_count) };
    let points: Vec<Vec3> = floats.chunks_exact(3).map(Vec3::from_slice).collect();
    let path = if g.spline_spacing > 0.0 {
        Route::spline(&points, g.spline_spacing)?
    } else if g.spline_spacing == 0.0 {
        Route::polyline(&points)?
    } else {
        return Err(invalid(format_args!(
            "spline_spacing must be 0 (a polyline) or above, got {}",
            g.spline_spacing
        )));
    };
    let facing = match g.facing {
        FF_FACING_PATH => Facing::Path,
        FF_FACING_TARGET => Facing::Target(vec3(g.facing_target)),
        FF_FACING_PATH_OFFSET => Facing::PathOffset(g.facing_angle),
        FF_FACING_DIRECTION => Facing::Direction(g.facing_angle),
        other => {
            return Err(invalid(format_args!(
                "facing {other} is not an FF_FACING_* mode"
            )));
        }
    };
    Ok(Goal {
        path,
        facing,
        speed: g.speed,
        stop_at_end: g.stop_at_end != 0,
    })
}

/// Spawns a character at the start of `goal`'s path, facing as the goal's mode says;
/// writes its id to `id`. Allocates (the path).
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `goal` null or readable, its points
/// 3 x `point_count` floats; `id` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_spawn(
    crowd: *mut FfCrowd,
    goal: *const FfGoal,
    id: *mut FfCharacterId,
) -> FfStatus {
    with_crowd(crowd, |c| {
        if id.is_null() {
            return Err(invalid("the id output is null"));
        }
        let goal = goal_from(goal)?;
        let new = c.crowd.spawn(goal)?;
        put(id, new.0, "the id output")
    })
}

/// Gives character `id` a new goal (it carries on from the path point nearest it).
/// Allocates (the path).
///
/// # Safety
/// As `ff_crowd_spawn`.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_set_goal(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    goal: *const FfGoal,
) -> FfStatus {
    with_crowd(crowd, |c| {
        c.crowd
            .index_of(CharacterId(id))
            .ok_or_else(|| unknown(id))?;
        let goal = goal_from(goal)?;
        Ok(c.crowd.set_goal(CharacterId(id), goal)?)
    })
}

/// Steers character `id` by a stick for this frame (call before `ff_crowd_update`): its
/// goal becomes the path a critically damped spring predicts from the stick. Forces no
/// search; no allocation once the path's storage has grown.
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `stick` null or readable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_steer(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    stick: *const FfStick,
    dt: f32,
) -> FfStatus {
    with_crowd(crowd, |c| {
        // SAFETY: the caller passes null or a readable `FfStick`.
        let s = unsafe { stick.as_ref() }.ok_or_else(|| invalid("the stick is null"))?;
        c.crowd
            .index_of(CharacterId(id))
            .ok_or_else(|| unknown(id))?;
        let stick = Stick {
            velocity: vec3(s.velocity),
            facing: (s.has_facing != 0).then_some(s.facing_yaw),
        };
        Ok(c.crowd.steer(CharacterId(id), stick, dt)?)
    })
}

/// Moves character `id` to `position` (3 floats) facing `yaw`; its feet are put down under
/// it at the next update.
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `position` null or 3 readable floats.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_teleport(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    position: *const f32,
    yaw: f32,
) -> FfStatus {
    with_crowd(crowd, |c| {
        if position.is_null() {
            return Err(invalid("the position is null"));
        }
        // SAFETY: not null, and the caller passes 3 readable floats.
        let p = unsafe { std::slice::from_raw_parts(position, 3) };
        c.crowd
            .index_of(CharacterId(id))
            .ok_or_else(|| unknown(id))?;
        Ok(c.crowd
            .teleport(CharacterId(id), Vec3::from_slice(p), yaw)?)
    })
}

/// Removes character `id` (`FF_UNKNOWN_CHARACTER` if there is none).
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY).
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_remove(crowd: *mut FfCrowd, id: FfCharacterId) -> FfStatus {
    with_crowd(crowd, |c| {
        if c.crowd.remove(CharacterId(id)) {
            Ok(())
        } else {
            Err(unknown(id))
        }
    })
}

/// A ground the engine ray-casts.
struct CallbackGround {
    raycast: FfRaycastFn,
    user: *mut c_void,
}

// SAFETY: the callback and its `user` pointer are documented as called from several threads
// at once; the caller promises they are thread-safe.
unsafe impl Sync for CallbackGround {}

impl Ground for CallbackGround {
    fn raycast_down(&self, x: f32, z: f32, from: f32) -> Option<Hit> {
        let mut hit = FfHit::default();
        // SAFETY: the caller's callback, called as its documented signature says, with a
        // pointer to a live `FfHit`.
        let found = unsafe { (self.raycast)(self.user, x, z, from, &mut hit) } != 0;
        let normal = vec3(hit.normal).normalize_or_zero();
        (found && hit.height.is_finite() && normal != Vec3::ZERO).then_some(Hit {
            height: hit.height,
            normal,
        })
    }
}

/// Advances the crowd by `dt` seconds on `ground` (null: flat at height 0), its searches
/// bounded by a budget (`budget_kind` one of `FF_BUDGET_*`, `amount` its blocks or
/// microseconds); writes what the frame did to `stats` (may be null). No allocation. The
/// ground's callback runs on this thread and the crowd's workers during the call.
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `ground` null or readable, its
/// callback thread-safe; `stats` null or writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_update(
    crowd: *mut FfCrowd,
    dt: f32,
    ground: *const FfGround,
    budget_kind: u32,
    amount: u64,
    stats: *mut FfFrameStats,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let budget = match budget_kind {
            FF_BUDGET_UNLIMITED => Budget::Unlimited,
            FF_BUDGET_BLOCKS => Budget::Blocks(amount),
            FF_BUDGET_MICROSECONDS => Budget::Time(Duration::from_micros(amount)),
            other => {
                return Err(invalid(format_args!(
                    "budget {other} is not an FF_BUDGET_* kind"
                )));
            }
        };
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(invalid(format_args!(
                "dt must be finite and not negative, got {dt}"
            )));
        }
        // SAFETY: the caller passes null or a readable `FfGround`.
        let ground = unsafe { ground.as_ref() }.copied();
        let s = match ground {
            Some(FfGround {
                raycast: Some(raycast),
                user,
                ..
            }) => c
                .crowd
                .update(dt, &CallbackGround { raycast, user }, budget),
            Some(g) => c.crowd.update(
                dt,
                &FlatGround {
                    height: g.flat_height,
                },
                budget,
            ),
            None => c.crowd.update(dt, &FlatGround { height: 0.0 }, budget),
        };
        if !stats.is_null() {
            let out = FfFrameStats {
                characters: s.characters as u32,
                requests: s.requests as u32,
                forced: s.forced as u32,
                searched: s.searched as u32,
                approximate: s.approximate as u32,
                deferred: s.deferred as u32,
                transitions: s.transitions as u32,
                no_match: s.no_match as u32,
                overdue: s.overdue as u32,
                longest_wait: s.longest_wait,
                blocks: s.blocks,
            };
            put(stats, out, "the stats")?;
        }
        Ok(())
    })
}

/// The characters' ids, in storage order (which a removal changes), into `ids` (`capacity`
/// of them); writes their number to `count` (also when `capacity` is too small).
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `ids` holds `capacity`; `count`
/// writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_ids(
    crowd: *mut FfCrowd,
    ids: *mut FfCharacterId,
    capacity: usize,
    count: *mut usize,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let all = c.crowd.ids();
        let o = fits(all.len(), capacity, ids, count, "the id buffer")?;
        for (i, id) in all.iter().enumerate() {
            o.set(i, id.0);
        }
        Ok(())
    })
}

/// Where character `id` is and what it plays.
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `out` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_character(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    out: *mut FfCharacterState,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let (cr, i) = (&c.crowd, CharacterId(id));
        let skeleton = cr.skeleton(i).ok_or_else(|| unknown(id))?;
        let joints = cr.data().database().schema().skeletons[skeleton]
            .joints
            .len();
        let state = FfCharacterState {
            position: cr.position(i).ok_or_else(|| unknown(id))?.to_array(),
            yaw: cr.yaw(i).ok_or_else(|| unknown(id))?,
            path_distance: cr.path_distance(i).ok_or_else(|| unknown(id))?,
            arrived: cr.arrived(i).ok_or_else(|| unknown(id))? as u8,
            frame: cr.frame(i).ok_or_else(|| unknown(id))?,
            skeleton: skeleton as u32,
            joints: joints as u32,
            transitions: cr.transitions(i).ok_or_else(|| unknown(id))?,
        };
        put(out, state, "the output")
    })
}

/// Character `id`'s feet after IK into `feet` (`capacity` of them); writes the number of
/// legs to `legs` (also when `capacity` is too small).
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `feet` holds `capacity`; `legs`
/// writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_feet(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    feet: *mut FfFoot,
    capacity: usize,
    legs: *mut usize,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let all = c.crowd.feet(CharacterId(id)).ok_or_else(|| unknown(id))?;
        let o = fits(all.len(), capacity, feet, legs, "the foot buffer")?;
        for (i, f) in all.enumerate() {
            o.set(
                i,
                FfFoot {
                    footbase: f.footbase.position.to_array(),
                    footbase_yaw: f.footbase.yaw,
                    target: f.target.position.to_array(),
                    target_yaw: f.target.yaw,
                    next: f.next.position.to_array(),
                    next_yaw: f.next.yaw,
                    next_normal: f.next_normal.to_array(),
                    heel: f.soles[0].to_array(),
                    toe: f.soles[1].to_array(),
                    planted: f.planted as u8,
                },
            );
        }
        Ok(())
    })
}

/// Writes character `id`'s pose, in model space or local.
fn write_pose(
    c: &mut CrowdInner,
    id: FfCharacterId,
    model: bool,
    rotations: *mut f32,
    translations: *mut f32,
    capacity: usize,
    joints: *mut usize,
) -> Result<(), Fail> {
    let i = CharacterId(id);
    if !c.crowd.settings().joints {
        return Err(invalid(
            "the pose needs the crowd's settings to compute joints (`joints`, on by default)",
        ));
    }
    let skeleton = c.crowd.skeleton(i).ok_or_else(|| unknown(id))?;
    let n = c.crowd.data().database().schema().skeletons[skeleton]
        .joints
        .len();
    room(n, capacity, joints, "the pose buffers (in joints)")?;
    let r = out(rotations, 4 * n, "rotations")?;
    let t = out(translations, 3 * n, "translations")?;
    put(joints, n, "the joint count")?;
    let (rot, pos) = (&mut c.rotations[..], &mut c.translations[..]);
    let written = if model {
        c.crowd.model_pose(i, rot, pos)?
    } else {
        c.crowd.local_pose(i, rot, pos)?
    };
    for j in 0..written {
        for (k, v) in rot[j].to_array().into_iter().enumerate() {
            r.set(4 * j + k, v);
        }
        for (k, v) in pos[j].to_array().into_iter().enumerate() {
            t.set(3 * j + k, v);
        }
    }
    Ok(())
}

/// Pose spaces of `ff_crowd_pose`: each joint relative to its parent (a root joint to the
/// character), what a skinned mesh's local transforms take.
pub const FF_POSE_LOCAL: u32 = 0;
/// Each joint relative to the character (its position and yaw).
pub const FF_POSE_MODEL: u32 = 1;

/// Character `id`'s pose after IK, in its skeleton's joint order (see
/// `ff_database_skeleton`): per joint a rotation (`x, y, z, w` into `rotations`, 4 floats)
/// and a translation (`x, y, z` into `translations`, 3 floats), in `space` (`FF_POSE_*`).
/// `capacity` is in joints; writes the joint count to `joints` (also when it is too small).
/// The skeleton's bind pose is its rest offsets with identity rotations. No allocation.
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `rotations` holds 4 x `capacity`
/// floats and `translations` 3 x `capacity`; `joints` writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_pose(
    crowd: *mut FfCrowd,
    id: FfCharacterId,
    space: u32,
    rotations: *mut f32,
    translations: *mut f32,
    capacity: usize,
    joints: *mut usize,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let model = match space {
            FF_POSE_LOCAL => false,
            FF_POSE_MODEL => true,
            other => {
                return Err(invalid(format_args!(
                    "space {other} is not an FF_POSE_* space"
                )));
            }
        };
        write_pose(c, id, model, rotations, translations, capacity, joints)
    })
}

/// The footsteps that landed in the last update (until the next one) into `events`
/// (`capacity` of them); writes their number to `count` (also when `capacity` is too
/// small).
///
/// # Safety
/// `crowd` is null or a live crowd (a call made during another answers FF_BUSY); `events` holds `capacity`; `count`
/// writable.
#[must_use]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ff_crowd_events(
    crowd: *mut FfCrowd,
    events: *mut FfFootstepEvent,
    capacity: usize,
    count: *mut usize,
) -> FfStatus {
    with_crowd(crowd, |c| {
        let all = c.crowd.events();
        let o = fits(all.len(), capacity, events, count, "the event buffer")?;
        for (i, e) in all.iter().enumerate() {
            o.set(
                i,
                FfFootstepEvent {
                    character: e.character.0,
                    foot: u32::from(e.foot),
                    landed: e.landed.to_array(),
                    predicted: e.predicted.unwrap_or(Vec3::ZERO).to_array(),
                    has_prediction: e.predicted.is_some() as u8,
                    interrupted: e.interrupted as u8,
                    corrective: e.corrective as u8,
                },
            );
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message() -> String {
        // SAFETY: `ff_last_error` returns a live NUL-terminated string.
        unsafe { CStr::from_ptr(ff_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    fn crowd() -> FfCrowd {
        let walk = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/synth/walk.bvh");
        let config = footfall::offline::bake::BakeConfig::default();
        let (bytes, _) = footfall::offline::bake::bake_to_bytes(&[walk], &config, &|| {}).unwrap();
        let db = Database::from_bytes(&bytes).unwrap();
        let data = LocomotionData::new(db).unwrap();
        FfCrowd {
            busy: AtomicBool::new(false),
            poisoned: AtomicBool::new(false),
            inner: UnsafeCell::new(CrowdInner {
                crowd: Crowd::new(data, Settings::default(), 1, 1).unwrap(),
                rotations: Vec::new(),
                translations: Vec::new(),
            }),
        }
    }

    #[test]
    fn a_panic_is_caught_reported_and_poisons_its_crowd() {
        assert_eq!(guard(|| panic!("boom")), FfStatus::FfPanic);
        assert!(message().contains("boom"), "{}", message());
        let mut c = crowd();
        let ptr: *mut FfCrowd = &mut c;
        assert_eq!(with_crowd(ptr, |_| Ok(())), FfStatus::FfOk);
        assert_eq!(message(), "");
        assert_eq!(with_crowd(ptr, |_| panic!("inside")), FfStatus::FfPanic);
        // SAFETY: `ptr` points at `c`, alive, (a call made during another answers FF_BUSY).
        let status =
            unsafe { ff_crowd_update(ptr, 0.016, std::ptr::null(), 0, 0, std::ptr::null_mut()) };
        assert_eq!(status, FfStatus::FfPanic);
        assert!(message().contains("poisoned"), "{}", message());
    }

    #[test]
    fn a_call_on_a_crowd_in_a_call_is_busy_and_changes_nothing() {
        let mut c = crowd();
        let ptr: *mut FfCrowd = &mut c;
        let inner = with_crowd(ptr, |_| {
            // SAFETY: `ptr` is live; the nested call must refuse, not alias.
            let nested = unsafe { ff_crowd_remove(ptr, 0) };
            assert_eq!(nested, FfStatus::FfBusy);
            assert!(message().contains("another call"), "{}", message());
            // Freeing it from inside leaves it alone.
            // SAFETY: as above.
            unsafe { ff_crowd_free(ptr) };
            Ok(())
        });
        assert_eq!(inner, FfStatus::FfOk);
        // Free again: the crowd still answers.
        assert_eq!(
            with_crowd(ptr, |c| {
                assert!(c.crowd.is_empty());
                Ok(())
            }),
            FfStatus::FfOk
        );
    }

    #[test]
    fn outputs_are_not_written_on_failure_and_short_buffers_get_the_count() {
        let mut c = crowd();
        let ptr: *mut FfCrowd = &mut c;
        let points = [0.0f32, 0.0, 0.0, 0.0, 0.0, 3.0];
        let goal = FfGoal {
            points: points.as_ptr(),
            point_count: 2,
            spline_spacing: 0.0,
            facing: FF_FACING_PATH,
            facing_target: [0.0; 3],
            facing_angle: 0.0,
            speed: 1.0,
            stop_at_end: 1,
        };
        let mut id = 0;
        // SAFETY: live locals and `c` in no other call.
        unsafe {
            assert_eq!(ff_crowd_spawn(ptr, &goal, &mut id), FfStatus::FfOk);
            let mut count = 77usize;
            // A null buffer with room claimed: invalid, and the count is left alone.
            assert_eq!(
                ff_crowd_ids(ptr, std::ptr::null_mut(), 4, &mut count),
                FfStatus::FfInvalidArgument
            );
            assert_eq!(count, 77);
            // Too small: the count it needs.
            let mut joints = 0usize;
            let mut one = [0.0f32; 4];
            assert_eq!(
                ff_crowd_pose(
                    ptr,
                    id,
                    FF_POSE_LOCAL,
                    one.as_mut_ptr(),
                    one.as_mut_ptr(),
                    1,
                    &mut joints
                ),
                FfStatus::FfBufferTooSmall
            );
            assert!(joints > 1);
            assert_eq!(one, [0.0; 4], "nothing written into a short buffer");
            // A misaligned buffer is refused.
            let mut raw = [0u32; 8];
            let odd = (raw.as_mut_ptr() as *mut u8).wrapping_add(1).cast::<u32>();
            assert_eq!(
                ff_crowd_ids(ptr, odd, 4, &mut count),
                FfStatus::FfInvalidArgument
            );
            // A spline so fine it would not fit in memory is an error, not an abort.
            let three = [0.0f32, 0.0, 0.0, 0.0, 0.0, 3.0, 3.0, 0.0, 5.0];
            let fine = FfGoal {
                points: three.as_ptr(),
                point_count: 3,
                spline_spacing: 1e-30,
                ..goal
            };
            assert_eq!(
                ff_crowd_spawn(ptr, &fine, &mut id),
                FfStatus::FfInvalidArgument
            );
            let many = FfGoal {
                point_count: usize::MAX / 2,
                ..goal
            };
            assert_eq!(
                ff_crowd_spawn(ptr, &many, &mut id),
                FfStatus::FfInvalidArgument
            );
        }
    }

    #[test]
    fn bad_arguments_are_answers() {
        let mut c = crowd();
        let ptr: *mut FfCrowd = &mut c;
        // SAFETY: `ptr` points at `c`, alive, (a call made during another answers FF_BUSY); the other pointers are null
        // or point at live locals.
        unsafe {
            assert_eq!(
                ff_crowd_update(ptr, f32::NAN, std::ptr::null(), 0, 0, std::ptr::null_mut()),
                FfStatus::FfInvalidArgument
            );
            assert_eq!(
                ff_crowd_update(ptr, 0.016, std::ptr::null(), 7, 0, std::ptr::null_mut()),
                FfStatus::FfInvalidArgument
            );
            let points = [0.0f32, 0.0, 0.0, 0.0, 0.0, 3.0];
            let mut goal = FfGoal {
                points: points.as_ptr(),
                point_count: 2,
                spline_spacing: 0.0,
                facing: 9,
                facing_target: [0.0; 3],
                facing_angle: 0.0,
                speed: 1.0,
                stop_at_end: 1,
            };
            let mut id = 0;
            assert_eq!(
                ff_crowd_spawn(ptr, &goal, &mut id),
                FfStatus::FfInvalidArgument
            );
            assert!(message().contains("FF_FACING"), "{}", message());
            goal.facing = FF_FACING_PATH;
            goal.spline_spacing = -1.0;
            assert_eq!(
                ff_crowd_spawn(ptr, &goal, &mut id),
                FfStatus::FfInvalidArgument
            );
            goal.spline_spacing = 0.0;
            assert_eq!(ff_crowd_spawn(ptr, &goal, &mut id), FfStatus::FfOk);
            assert_eq!(
                ff_crowd_spawn(ptr, &goal, std::ptr::null_mut()),
                FfStatus::FfInvalidArgument
            );
            let stick = FfStick {
                velocity: [f32::INFINITY, 0.0, 0.0],
                ..FfStick::default()
            };
            assert_eq!(
                ff_crowd_steer(ptr, id, &stick, 0.016),
                FfStatus::FfInvalidArgument
            );
            assert_eq!(
                ff_crowd_steer(ptr, id + 1, &FfStick::default(), 0.016),
                FfStatus::FfUnknownCharacter
            );
            let mut count = 0;
            assert_eq!(
                ff_crowd_ids(ptr, std::ptr::null_mut(), 0, &mut count),
                FfStatus::FfBufferTooSmall
            );
            assert_eq!(count, 1);
            let mut db = std::ptr::null_mut();
            let bad = c"../data/synth/walk.bvh";
            assert_eq!(
                ff_database_open(bad.as_ptr(), 1, &mut db),
                FfStatus::FfInvalidDatabase
            );
            assert!(db.is_null());
            assert_eq!(
                ff_database_info(std::ptr::null(), std::ptr::null_mut()),
                FfStatus::FfInvalidArgument
            );
        }
    }

    unsafe extern "C" fn nan_ground(_: *mut c_void, _: f32, _: f32, _: f32, hit: *mut FfHit) -> u8 {
        // SAFETY: the crowd passes a live `FfHit`.
        unsafe {
            (*hit).height = f32::NAN;
            (*hit).normal = [0.0, 1.0, 0.0];
        }
        1
    }

    unsafe extern "C" fn flat_ground(
        _: *mut c_void,
        _: f32,
        _: f32,
        _: f32,
        hit: *mut FfHit,
    ) -> u8 {
        // SAFETY: the crowd passes a live `FfHit`.
        unsafe {
            (*hit).height = 0.25;
            (*hit).normal = [0.0, 2.0, 0.0];
        }
        1
    }

    #[test]
    fn a_callbacks_hit_is_checked_and_its_normal_made_unit() {
        let nan = CallbackGround {
            raycast: nan_ground,
            user: std::ptr::null_mut(),
        };
        assert_eq!(nan.raycast_down(0.0, 0.0, 10.0), None);
        let flat = CallbackGround {
            raycast: flat_ground,
            user: std::ptr::null_mut(),
        };
        assert_eq!(
            flat.raycast_down(0.0, 0.0, 10.0),
            Some(Hit {
                height: 0.25,
                normal: Vec3::Y
            })
        );
    }
}
