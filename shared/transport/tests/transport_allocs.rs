//! The transport's per-tick calls, on real iceoryx2 shared memory in one process,
//! counted by the same counting allocator the binaries install: draining, notifying
//! and waiting allocate nothing once the ports exist; publishing allocates exactly
//! what iceoryx2 0.10 allocates per loaned sample (one small state object), booked
//! apart by `alloc_count::in_iceoryx2_publish`, and nothing else.

use std::time::Duration;

use shared::msg::{Bsm, TxMeta};
use transport::alloc_count::{CountingAlloc, allocations, iceoryx2_publish_allocations};
use transport::{Domain, RunServices, RunSize, WakeKind};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// Allocations made by `f`, besides those inside iceoryx2's publish.
fn allocs_of(mut f: impl FnMut()) -> u64 {
    let (before, publish) = (allocations(), iceoryx2_publish_allocations());
    f();
    (allocations() - before) - (iceoryx2_publish_allocations() - publish)
}

/// Removes the test's shared-memory files however the test ends (declared first, it
/// drops last, after every port).
struct Cleanup(String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        transport::remove_domain_files(&self.0);
    }
}

#[test]
fn publishing_draining_notifying_and_waiting_allocate_nothing() {
    for wake in WakeKind::ALL {
        allocate_nothing_with(wake);
    }
}

/// The barrier's wake-ups on `wake` (and the pub-sub calls, the same either way).
fn allocate_nothing_with(wake: WakeKind) {
    let run_id = format!("t{}allocs{wake}", std::process::id());
    let _cleanup = Cleanup(run_id.clone());
    let domain = Domain::new(&run_id).unwrap();
    let node = domain.nodes("allocs", wake).unwrap();
    let size = RunSize {
        vehicles: 2,
        rsus: 1,
    };
    let s = RunServices::build(&node, transport::Role::Creator, size, &[1, 2]).unwrap();
    let bsm_pub = transport::publisher(&s.bsm, "bsm").unwrap();
    let bsm_sub = transport::subscriber(&s.bsm, "bsm").unwrap();
    let tick_pub = transport::publisher(&s.tick, "tick").unwrap();
    let tick_sub = transport::subscriber(&s.tick, "tick").unwrap();
    let notifier = s.tick_event.notifier("tick", 0).unwrap();
    let listener = s.tick_event.listener("tick").unwrap();
    assert_eq!(s.tick_event.kind(), wake);
    let tick = shared::msg::Tick::default();
    let meta = TxMeta {
        true_x_m: 1.0,
        ..TxMeta::default()
    };

    let mut seen = 0u64;
    let round = |seen: &mut u64| {
        transport::send_air(&bsm_pub, meta, Bsm::default(), "bsm").unwrap();
        transport::drain_air(&bsm_sub, "bsm", |_, _| *seen += 1).unwrap();
        transport::send(&tick_pub, tick, "tick").unwrap();
        transport::drain(&tick_sub, "tick", |_| *seen += 1).unwrap();
        notifier.notify("tick").unwrap();
        listener
            .wait("tick", Duration::from_millis(10), |_| *seen += 1)
            .unwrap();
    };
    // Warm-up: first use of every port.
    for _ in 0..10 {
        round(&mut seen);
    }
    let each = [
        (
            "send_air",
            allocs_of(|| transport::send_air(&bsm_pub, meta, Bsm::default(), "bsm").unwrap()),
        ),
        (
            "drain_air",
            allocs_of(|| transport::drain_air(&bsm_sub, "bsm", |_, _| seen += 1).unwrap()),
        ),
        (
            "send",
            allocs_of(|| transport::send(&tick_pub, tick, "tick").unwrap()),
        ),
        (
            "drain",
            allocs_of(|| transport::drain(&tick_sub, "tick", |_| seen += 1).unwrap()),
        ),
        ("notify", allocs_of(|| notifier.notify("tick").unwrap())),
        (
            "wait",
            allocs_of(|| {
                listener
                    .wait("tick", Duration::from_millis(10), |_| seen += 1)
                    .unwrap();
            }),
        ),
        (
            "wait, nothing fired",
            allocs_of(|| {
                listener
                    .wait("tick", Duration::from_millis(1), |_| seen += 1)
                    .unwrap();
            }),
        ),
    ];
    assert!(seen > 30);
    // What iceoryx2 allocates per publish: one allocation a sample, no more.
    let publish = iceoryx2_publish_allocations();
    transport::send(&tick_pub, tick, "tick").unwrap();
    transport::send(&tick_pub, tick, "tick").unwrap();
    let per_publish = (iceoryx2_publish_allocations() - publish) as f64 / 2.0;
    assert_eq!(per_publish, 1.0);
    let allocating: Vec<_> = each.iter().filter(|(_, n)| *n > 0).collect();
    assert!(allocating.is_empty(), "{wake}: {each:?}");
}
