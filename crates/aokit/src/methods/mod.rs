//! The AO techniques, one per file. No method imports another.

pub mod discs;
pub mod lightsphere;
pub mod reference;
