//! The library's integration tests, as one test binary (one link instead of one per file):
//! each module is one subject. The tests that count allocations (`*_alloc.rs`, a global
//! allocator of their own) and the fuzz targets (`fuzz.rs`, an allocation cap) stay binaries of
//! their own.

mod animated;
mod closed_forms;
mod conformance;
mod convex;
mod discs;
mod hemiraster;
mod io;
mod lightsphere;
mod objects;
mod planar;
mod ply_parity;
mod raytrace;
mod screen;
mod support;
mod texture;
