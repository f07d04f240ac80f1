//! The disc method's per-frame path (update + solve) allocates nothing: counted with a global
//! allocator, in a one-worker thread pool built beforehand. (With several workers rayon's own
//! work-stealing deques may grow now and then — an allocation of the scheduler, not the method —
//! so a count across threads would be flaky.)

use aokit::methods::discs::{DiscSettings, DiscSolver};
mod counting;

#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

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
        let before = counting::allocations();
        for frame in 0..5 {
            for (m, p) in moved.iter_mut().zip(&mesh.positions) {
                *m = *p * (1.0 + 0.05 * (frame as f32 + p.y).sin());
            }
            solver.update(&moved);
            solver.solve();
        }
        let during = counting::allocations() - before;
        assert_eq!(
            during, 0,
            "{threads} thread(s): {during} allocations in 5 frames"
        );
        assert!(solver.visibility().iter().all(|v| v.is_finite()));
    });
}
