//! Cameras (and, for the image-space methods, rasterization).

mod camera;
pub mod denoise;
pub mod depth;
pub mod gbuffer;

pub use camera::Camera;
pub use depth::DepthMap;
pub use gbuffer::GBuffer;
