//! Cameras (and, for the image-space methods, rasterization).

mod camera;

pub use camera::Camera;
