//! A step of every estimator must not touch the heap: counted with a global allocator that
#![allow(unsafe_code)] // a global allocator cannot be written without it
//! tallies every allocation made by this test binary.

use limbtrack_core::estimators::gating::Gating;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn tracking_steps_do_not_allocate() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim =
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &SimulationParams { duration: 3.0, ..Default::default() })
            .unwrap();
    let (m, width) = (18, 15);
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
        let mut params = FilterParams::from_model(&model);
        // Gating on, so its checks are part of what is counted.
        params.gating = Some(Gating::with_probability(0.9999, 0.0).unwrap());
        let mut tracker =
            Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
        // Latency compensation on, so the prediction of the reported state is counted too.
        tracker.set_latency(0.01).unwrap();
        let count = sim.t.len();
        let (mut mean, mut std, mut cov) =
            (vec![0.0; count * width], vec![0.0; count * width], vec![0.0; count * width * width]);
        let mut rejected = vec![false; count * 6];
        // The first samples initialize the state and size the scratch storage.
        tracker.run(&sim.t[..20], &sim.z[..20 * m], None).unwrap();
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        let out = Outputs {
            mean: &mut mean[20 * width..],
            std: &mut std[20 * width..],
            cov: Some(&mut cov[20 * width * width..]),
            rejected: Some(&mut rejected[20 * 6..]),
            bias: None,
            base: None,
        };
        tracker.run(&sim.t[20..], &sim.z[20 * m..], Some(out)).unwrap();
        let allocations = ALLOCATIONS.load(Ordering::SeqCst) - before;
        assert_eq!(allocations, 0, "{name}: {allocations} allocations over {} steps", count - 20);
    }
}
