//! aokit: ambient occlusion for triangle meshes.
//!
//! Every technique of Knecht's survey ("State of the Art Report on Ambient Occlusion", 2007),
//! each checked against a Monte Carlo ray-traced reference of the survey's eq. 1.
//!
//! # Guide
//!
//! - [`scene`]: meshes placed by transforms; [`mesh::io`] reads OBJ, PLY, glTF and aokit's scene
//!   files into one and writes PLY, glTF and PNG.
//! - [`registry`]: every method by name, with its [`method::MethodInfo`]; [`methods`]: one module
//!   per technique, each opening with its paper, its deviations and a runnable example.
//! - [`method`]: the traits — [`method::AoMethod`] (settings, then `prepare` on a scene) and
//!   [`method::PreparedAo`] (`evaluate` on [`method::Receivers`]: vertices, points or pixels).
//! - [`mod@settings`]: how a method declares its settings once.
//! - [`eval`]: comparisons against the reference, metrics, the conformance matrix.
//! - [`animated`]: skinned glTF characters and the two learned pose → AO models.
//! - [`texture`], [`raster`], [`raytrace`], [`sh`], [`precomputed`]: texel layouts, cameras and
//!   G-buffers, the BVH, spherical harmonics, and precomputed occluder files.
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

// The public API, in reading order (see the guide above).
pub mod animated;
pub mod error;
pub mod eval;
pub mod mesh;
pub mod method;
pub mod methods;
pub mod precomputed;
pub mod raster;
pub mod raytrace;
pub mod registry;
pub mod scene;
pub mod settings;
pub mod sh;
pub mod texture;

// Building blocks the methods share, public for aokit's command line and its integration tests
// (which check them against closed forms) but not part of the documented API.
#[doc(hidden)]
pub mod assets;
// Checksummed binary containers of aokit's own files (the fuzz targets seal mutated bodies to
// reach the parsers behind the checksum).
#[doc(hidden)]
pub mod binfile;
#[doc(hidden)]
pub mod cap;
#[doc(hidden)]
pub mod convex;
#[doc(hidden)]
pub mod occluder;
#[doc(hidden)]
pub mod planar;
#[doc(hidden)]
pub mod sampling;

mod environment;
mod lanes;

pub use error::{Error, ErrorKind, Result};
