//! Cameras (and, for the image-space methods, rasterization).

mod camera;
pub mod depth;

pub use camera::Camera;
pub use depth::DepthMap;
