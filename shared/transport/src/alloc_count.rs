//! Counting heap allocations, to show that the lockstep loops allocate nothing per
//! tick (Performance issue). Every binary installs [`CountingAlloc`] as its global
//! allocator: it forwards to the system allocator and adds one to a counter of the
//! calling thread, which costs nothing measurable. The count is per thread because the
//! lockstep loops are one thread each, and the plant's recorder thread may allocate
//! (it serialises every message to JSON). [`TickAllocs`] turns the count into a
//! per-tick account, and when `V2X_ALLOC_REPORT` names a folder, each process writes
//! its account there at exit (`tests/tests/alloc_run.rs` reads them).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

thread_local! {
    // Const-initialised and without a destructor: safe to touch from the allocator.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    // Of those, made inside iceoryx2's publish (see `in_iceoryx2_publish`).
    static IN_PUBLISH: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // During thread teardown the slot may be gone; nothing to count then.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
    if TRACE_LEFT.try_with(Cell::get).unwrap_or(0) > 0
        && !PUBLISHING.try_with(Cell::get).unwrap_or(true)
        && !IN_TRACE.with(|t| t.replace(true))
    {
        // Finding an allocation (`V2X_ALLOC_TRACE=N`): the first N after warm-up
        // print where they come from. The printing allocates; the guard keeps it
        // from recursing.
        let _ = TRACE_LEFT.try_with(|c| c.set(c.get() - 1));
        eprintln!(
            "allocation in a lockstep loop:\n{}",
            std::backtrace::Backtrace::force_capture()
        );
        IN_TRACE.with(|t| t.set(false));
    }
}

thread_local! {
    static TRACE_LEFT: Cell<u64> = const { Cell::new(0) };
    static PUBLISHING: Cell<bool> = const { Cell::new(false) };
    static IN_TRACE: Cell<bool> = const { Cell::new(false) };
}

/// The system allocator, counting allocations and reallocations.
pub struct CountingAlloc;

// SAFETY: every call is forwarded unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the counter has no effect on the memory handed out.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout (see above).
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: `ptr` and `layout` come from this allocator, i.e. from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` and `layout` come from this allocator, i.e. from `System`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Heap allocations (and reallocations) of the calling thread so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// Of [`allocations`], those made inside [`in_iceoryx2_publish`].
pub fn iceoryx2_publish_allocations() -> u64 {
    IN_PUBLISH.try_with(Cell::get).unwrap_or(0)
}

/// Run `f`, an iceoryx2 loan-and-send, and book its allocations apart: iceoryx2 0.10
/// puts a small reference-counted state on the heap for every sample it loans
/// (`ChunkMutSharedState::new`, 48 bytes, freed when the sample is sent), which no
/// API of that version avoids. Accounts report them separately, so that what is ours
/// stays visible and must be zero.
pub fn in_iceoryx2_publish<R>(f: impl FnOnce() -> R) -> R {
    let before = allocations();
    let _ = PUBLISHING.try_with(|p| p.set(true));
    let r = f();
    let _ = PUBLISHING.try_with(|p| p.set(false));
    let during = allocations() - before;
    let _ = IN_PUBLISH.try_with(|c| c.set(c.get() + during));
    r
}

/// Environment variable naming the folder where processes write their account.
pub const REPORT_ENV: &str = "V2X_ALLOC_REPORT";

/// A loop's first this many ticks are its start-up: buffers reach their working size
/// while the first messages of every kind arrive (the first plan, SPaT, BSMs of every
/// car). Counted from the first tick the loop sees: a car entering during the run
/// starts up when it enters.
pub const WARMUP_TICKS: u64 = 100;

/// A lockstep loop's allocations, tick by tick, after [`WARMUP_TICKS`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickAllocs {
    report_to: Option<PathBuf>,
    process: String,
    last: u64,
    last_publish: u64,
    /// `V2X_ALLOC_TRACE`: print where the first this many allocations come from.
    trace: Option<u64>,
    /// The first tick this loop saw.
    first_k: Option<u64>,
    /// Allocations inside iceoryx2's publish on counted ticks (one per sample sent).
    pub iceoryx2_publish_allocations: u64,
    /// Ticks counted (after warm-up).
    ///
    /// Allocations inside [`in_iceoryx2_publish`] are not in `allocations`.
    pub ticks: u64,
    /// Of those, ticks that allocated, and their allocations.
    pub allocating_ticks: u64,
    pub allocations: u64,
    /// Ticks that did work the loop declares as not per tick (the RSU's replanning
    /// when a car enters range), and their allocations; counted apart.
    pub excused_ticks: u64,
    pub excused_allocations: u64,
    /// The first tick that allocated without excuse.
    pub first_allocating_k: Option<u64>,
}

impl TickAllocs {
    /// An account for `process` (a file name stem such as `vehicle_3`), reported at
    /// [`finish`](Self::finish) if `V2X_ALLOC_REPORT` is set.
    pub fn from_env(process: &str) -> Self {
        Self {
            report_to: std::env::var_os(REPORT_ENV).map(PathBuf::from),
            process: process.to_string(),
            last: allocations(),
            last_publish: iceoryx2_publish_allocations(),
            trace: std::env::var("V2X_ALLOC_TRACE")
                .ok()
                .and_then(|n| n.parse().ok()),
            ..Self::default()
        }
    }

    /// Mark the end of tick `k`'s work; `excused` when the tick did declared
    /// non-periodic work.
    pub fn tick_done(&mut self, k: u64, excused: bool) {
        let now = allocations();
        let now_publish = iceoryx2_publish_allocations();
        let publish = now_publish.wrapping_sub(self.last_publish);
        let during = now.wrapping_sub(self.last).wrapping_sub(publish);
        self.last = now;
        self.last_publish = now_publish;
        let since_first = k - *self.first_k.get_or_insert(k);
        if since_first < WARMUP_TICKS {
            return;
        }
        if since_first == WARMUP_TICKS
            && let Some(n) = self.trace
        {
            let _ = TRACE_LEFT.try_with(|c| c.set(n));
        }
        self.iceoryx2_publish_allocations += publish;
        if excused {
            self.excused_ticks += 1;
            self.excused_allocations += during;
            return;
        }
        self.ticks += 1;
        if during > 0 {
            self.allocating_ticks += 1;
            self.allocations += during;
            self.first_allocating_k.get_or_insert(k);
        }
    }

    /// The account as one JSON object.
    pub fn to_json(&self) -> String {
        serde_json::json!({
            "process": self.process,
            "warmup_ticks": WARMUP_TICKS,
            "ticks": self.ticks,
            "allocating_ticks": self.allocating_ticks,
            "allocations": self.allocations,
            "excused_ticks": self.excused_ticks,
            "excused_allocations": self.excused_allocations,
            "first_allocating_k": self.first_allocating_k,
            "iceoryx2_publish_allocations": self.iceoryx2_publish_allocations,
        })
        .to_string()
    }

    /// Write the account to `$V2X_ALLOC_REPORT/<process>.json`, if asked to.
    pub fn finish(&self) -> std::io::Result<()> {
        match &self.report_to {
            Some(dir) => std::fs::write(dir.join(format!("{}.json", self.process)), self.to_json()),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_account_counts_only_ticks_after_warm_up_and_sets_excused_ones_apart() {
        let mut a = TickAllocs::default();
        // Without the counting allocator installed (unit tests), feed the counter by
        // hand through `last`.
        let at = |a: &mut TickAllocs, k: u64, allocs: u64, excused: bool| {
            a.last = allocations().wrapping_sub(allocs);
            a.tick_done(k, excused);
        };
        at(&mut a, 0, 3, false);
        at(&mut a, 5, 3, false);
        assert_eq!(a.ticks, 0, "warm-up is not counted");
        at(&mut a, WARMUP_TICKS, 0, false);
        at(&mut a, WARMUP_TICKS + 1, 2, false);
        at(&mut a, WARMUP_TICKS + 2, 7, true);
        assert_eq!((a.ticks, a.allocating_ticks, a.allocations), (2, 1, 2));
        assert_eq!((a.excused_ticks, a.excused_allocations), (1, 7));
        assert_eq!(a.first_allocating_k, Some(WARMUP_TICKS + 1));
        assert!(a.to_json().contains("\"allocating_ticks\":1"));
        // A loop that starts late (a car entering during the run) warms up from its
        // own first tick.
        let mut late = TickAllocs::default();
        at(&mut late, 5000, 9, false);
        at(&mut late, 5000 + WARMUP_TICKS - 1, 9, false);
        assert_eq!(late.ticks, 0);
        at(&mut late, 5000 + WARMUP_TICKS, 1, false);
        assert_eq!((late.ticks, late.allocations), (1, 1));
    }
}
