//! An RK4 control step of a held grasp allocates nothing: every buffer of the step (stages,
//! workspace, report) is kept between steps. Counted per thread by a counting allocator.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use handsim_plant::spec::RollingForm;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as this method.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as this method.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

#[test]
fn rk4_steps_of_a_held_grasp_allocate_nothing() {
    for substeps in [1, 4] {
        let mut plant = common::plant(&common::paper000(0.0, RollingForm::Exact), common::rk4(substeps));
        let zero = vec![0.0; plant.model().joint_count()];
        plant.step(1_000_000, &zero).expect("step"); // first step sizes the RK4 stages
        let before = ALLOCATIONS.with(Cell::get);
        for _ in 0..20 {
            let report = plant.step(1_000_000, &zero).expect("step");
            assert!(report.events.is_empty(), "{:?}", report.events);
        }
        let allocations = ALLOCATIONS.with(Cell::get) - before;
        assert_eq!(
            allocations, 0,
            "{substeps} substeps: {allocations} allocations in 20 steps"
        );
    }
}
