//! The disc method's per-frame path (update + solve) allocates nothing: counted with a global
//! allocator, in a one-worker thread pool built beforehand. (With several workers rayon's own
//! work-stealing deques may grow now and then — an allocation of the scheduler, not the method —
//! so a count across threads would be flaky.)

use aokit::methods::discs::{DiscSettings, DiscSolver};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn frames_allocate_nothing() {
    let mesh = aokit::mesh::shapes::uv_sphere(glam::Vec3::ZERO, 1.0, 24, 48);
    let threads = 1;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut solver = DiscSolver::new(&mesh.positions, &mesh.triangles, DiscSettings::default());
        let mut moved = mesh.positions.clone();
        solver.solve(); // warm up the pool's worker
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for frame in 0..5 {
            for (m, p) in moved.iter_mut().zip(&mesh.positions) {
                *m = *p * (1.0 + 0.05 * (frame as f32 + p.y).sin());
            }
            solver.update(&moved);
            solver.solve();
        }
        let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(
            during, 0,
            "{threads} thread(s): {during} allocations in 5 frames"
        );
        assert!(solver.visibility().iter().all(|v| v.is_finite()));
    });
}
