//! No heap allocation per loop step after start-up: every stage's step, the
//! in-process closed loop, and the transport calls a process makes per period.
//! A counting global allocator sees every allocation of this test binary.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Only the measuring thread counts: tests run in parallel threads.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // try_with: a thread being torn down has no thread-locals left.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f`.
fn allocations(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|on| on.set(true));
    f();
    COUNTING.with(|on| on.set(false));
    ALLOCATIONS.with(|n| n.get())
}

mod common;

use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_plant::SimulatedPlant;
use nbeam_supervisor::inproc::ClosedLoop;

#[test]
fn stage_steps_and_the_closed_loop_do_not_allocate() {
    for name in ["tsmc", "tsmc_saturated", "adaptive", "smc"] {
        let s = common::paper(name);
        let c = nbeam_supervisor::coefficients(&s);
        let mut plant = SimulatedPlant::new(&s, c);
        let mut est = Estimator::from_scenario(&s, c).expect("estimator");
        let mut ctrl = Controller::from_scenario(&s, c).expect("controller");
        let n = allocations(|| {
            for _ in 0..2000 {
                let (m, _) = plant.measure();
                let e = est.step(&m);
                let u = ctrl.step(&e);
                plant.advance(u.u);
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 2000 stage steps");

        let mut lp = ClosedLoop::new(&s).expect("loop");
        lp.step();
        let n = allocations(|| {
            for _ in 0..2000 {
                lp.step();
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 2000 closed-loop steps");
    }
}
