//! The command line's end-to-end tests, as one test binary (one link instead of one per file):
//! each module is one subject.

mod batch;
mod cli;
mod report;
mod texture;
mod writers;

/// A unit box standing on a 6 × 6 ground quad, as OBJ text, shifted along x by `dx` (so that
/// files can differ). Vertex k of the box has x from bit 1, y from bit 2, z from bit 4: the four
/// walls and the top.
pub fn box_on_ground_obj(dx: f32) -> String {
    let mut s = format!(
        "v {a} 0 -3\nv {b} 0 -3\nv {b} 0 3\nv {a} 0 3\nf 1 3 2\nf 1 4 3\n",
        a = -3.0 + dx,
        b = 3.0 + dx
    );
    for k in 0..8 {
        s += &format!(
            "v {} {} {}\n",
            if k & 1 != 0 { 0.5 + dx } else { -0.5 + dx },
            if k & 2 != 0 { 1.0 } else { 0.0 },
            if k & 4 != 0 { 0.5 } else { -0.5 }
        );
    }
    for q in [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [2, 6, 7, 3],
    ] {
        let q = q.map(|i| i + 5);
        s += &format!(
            "f {} {} {}\nf {} {} {}\n",
            q[0], q[1], q[2], q[0], q[2], q[3]
        );
    }
    s
}
