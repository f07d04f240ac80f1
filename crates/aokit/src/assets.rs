//! The small meshes shipped inside aokit (sources and licences in `assets/ATTRIBUTION.md`): the
//! conformance matrix's corpus is built from them, and the command line's demo and report use
//! the same bytes, so each is linked in once.

/// The Stanford bunny (a range scan), as an OBJ file.
pub const BUNNY_OBJ: &[u8] = include_bytes!("../../../assets/stanford-bunny.obj");
/// Spot the cow (a quad-remeshed model with a UV layout), as an OBJ file.
pub const SPOT_OBJ: &[u8] = include_bytes!("../../../assets/spot.obj");
/// The Utah teapot (open boundaries, intersecting parts), as an OBJ file.
pub const TEAPOT_OBJ: &[u8] = include_bytes!("../../../assets/teapot.obj");
