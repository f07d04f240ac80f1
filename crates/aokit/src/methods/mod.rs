//! The AO techniques, one per file. No method imports another.

pub mod discs;
pub mod fields;
pub mod grid;
pub mod gtao;
pub mod hemiraster;
pub mod lightsphere;
pub mod reference;
pub mod screen;
