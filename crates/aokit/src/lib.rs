//! aokit: ambient occlusion for triangle meshes.
//!
//! Every technique of Knecht's survey ("State of the Art Report on Ambient Occlusion", 2007),
//! each checked against a Monte Carlo ray-traced reference of the survey's eq. 1.
//!
//! Convention: aokit reports **visibility** `V = 1 − ao`, where `ao` is eq. 1 (the
//! cosine-weighted occluded fraction of the hemisphere): 1 = fully open, 0 = fully blocked.
//!
//! ```
//! use aokit::{method::{Params, Receivers, no_progress}, mesh::Mesh, registry, scene::Scene};
//! use glam::Vec3;
//!
//! // A unit square floor with a point above it: nothing blocks the sky.
//! let positions = vec![Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 0.0, -1.0),
//!                      Vec3::new(1.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, 1.0)];
//! let (mesh, stats) = Mesh::from_parts(positions, vec![[0, 2, 1], [0, 3, 2]], None, None).unwrap();
//! let scene = Scene::from_mesh(mesh, stats);
//! let method = registry::create("reference", &Params::new().with("samples", 64)).unwrap();
//! // Preparation builds what the method needs (here the scene's BVH, shared by every method).
//! let mut prepared = method.prepare(&scene).unwrap();
//! let out = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap();
//! assert!(out.visibility.iter().all(|&v| v == 1.0));
//! ```

pub mod animated;
pub mod assets;
// Checksummed binary containers of aokit's own files; not part of the API (public for the fuzz
// targets, which seal mutated bodies to reach the parsers behind the checksum).
#[doc(hidden)]
pub mod binfile;
pub mod cap;
mod environment;
pub mod error;
pub mod eval;
mod lanes;
pub mod mesh;
pub mod method;
pub mod methods;
pub mod occluder;
pub mod planar;
pub mod precomputed;
pub mod raster;
pub mod raytrace;
pub mod registry;
pub mod sampling;
pub mod scene;
pub mod settings;
pub mod sh;
pub mod texture;

pub use error::{Error, ErrorKind, Result};
