//! The control tick allocates nothing on the heap after `Controller::new`.

mod common;

use common::{Q0, Spheres, lwr4, point_at, seed_circle};
use control::{Controller, ControllerConfig, Policy};
use priority::SolverKind;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the measuring thread counts: libtest's own threads allocate when they like.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Both policies and both solvers, an obstacle beside the elbow that brings tasks in and out,
/// and a target that drives joints into their limits: 3,000 ticks, zero allocations.
#[test]
fn a_tick_allocates_nothing() {
    let chain = lwr4();
    let elbow = point_at(&chain, "link_4", [0.0; 3], &Q0);
    let ball = Spheres::one([elbow.x + 0.13, elbow.y - 0.075, elbow.z - 0.15], 0.04);
    for solver in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
        for policy in [Policy::Always, Policy::OnDanger] {
            let cfg = ControllerConfig {
                policy,
                solver,
                ..ControllerConfig::default()
            };
            let dt = cfg.dt;
            let mut c = Controller::new(chain.clone(), cfg, seed_circle(&chain, &Q0)).unwrap();
            let mut q = Q0.to_vec();
            COUNTING.with(|c| c.set(true));
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            drop(std::hint::black_box(Box::new(1.0)));
            assert_eq!(
                ALLOCATIONS.load(Ordering::Relaxed) - before,
                1,
                "the counter counts"
            );
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let mut order_changes = 0;
            for k in 0..3000 {
                let r = c.step(k as f64 * dt, &q, &ball).unwrap();
                order_changes += usize::from(r.order_changed);
                for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
                    *qi += v * dt;
                }
            }
            let after = ALLOCATIONS.load(Ordering::Relaxed);
            COUNTING.with(|c| c.set(false));
            assert_eq!(
                after - before,
                0,
                "{solver:?} {policy:?}: {} allocations",
                after - before
            );
            if policy == Policy::OnDanger {
                assert!(order_changes > 0, "the run should insert and remove tasks");
            }
        }
    }
}
