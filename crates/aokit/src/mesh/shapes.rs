//! Procedural meshes for scenes with closed-form answers, tests and the demo.
//! All are y-up and wound counter-clockwise seen from outside (or from the open side).
//!
//! Each shape has a checked constructor (`try_…`) for sizes that come from input, such as a
//! scene file's built-in shapes: it refuses sizes that are not finite, not positive, below
//! [`MIN_SIZE`] or above [`MAX_COORDINATE`], and divisions beyond [`MAX_DIVISIONS`], with a
//! one-line error naming the shape and the parameter. The plain constructors are for sizes
//! written in code (tests, the demo) and panic with that same message on such a size.

use super::{Mesh, MAX_COORDINATE};
use crate::error::{Error, Result};
use glam::Vec3;

/// The smallest size (side, extent, radius) a shape takes: a tenth of the smallest scene aokit
/// supports (1e-6 units), so that such scenes can still hold smaller parts, and far above where
/// the f32 normals of a shape's smallest triangles underflow (about 1e-10 for a sphere's
/// polar triangles) and its faces would be dropped as degenerate.
pub const MIN_SIZE: f32 = 1e-7;

/// The most divisions (quads along a side, stacks, slices, segments) a shape takes: keeps its
/// vertex count, at most about 1.7e7, within u32 indices and memory.
pub const MAX_DIVISIONS: u32 = 4096;

/// Checks a size parameter of a shape (`shape: param` in the message).
pub fn check_size(shape: &str, param: &str, v: f32) -> Result<()> {
    let why = if !v.is_finite() {
        "is not finite".to_string()
    } else if v <= 0.0 {
        "must be positive".to_string()
    } else if v < MIN_SIZE {
        format!("is below the smallest size {MIN_SIZE:e}")
    } else if v > MAX_COORDINATE {
        format!("is above the largest coordinate {MAX_COORDINATE:e}")
    } else {
        return Ok(());
    };
    // `{:?}` writes 1e-30 as such, where `{}` would spell out thirty zeros.
    Err(Error::parameter(format!("{shape}: {param} {v:?} {why}")))
}

fn check_divisions(shape: &str, param: &str, n: u32, min: u32) -> Result<()> {
    if !(min..=MAX_DIVISIONS).contains(&n) {
        return Err(Error::parameter(format!(
            "{shape}: {param} {n} is not in {min}..={MAX_DIVISIONS}"
        )));
    }
    Ok(())
}

fn check_point(shape: &str, param: &str, p: Vec3) -> Result<()> {
    if !p.is_finite() || p.abs().max_element() > MAX_COORDINATE {
        return Err(Error::parameter(format!(
            "{shape}: {param} ({:?}, {:?}, {:?}) is not finite or beyond ±{MAX_COORDINATE:e}",
            p.x, p.y, p.z
        )));
    }
    Ok(())
}

/// Panics with a checked constructor's one-line message: for sizes written in code.
fn expect_valid(mesh: Result<Mesh>) -> Mesh {
    mesh.unwrap_or_else(|e| panic!("{}", e.message))
}

/// A square grid in the plane `y = centre.y`, facing +y, `2·half` wide, `n × n` quads (at
/// least one).
pub fn plane_grid(centre: Vec3, half: f32, n: u32) -> Mesh {
    expect_valid(try_plane_grid(centre, half, n.max(1)))
}

/// [`plane_grid`], its size (`2·half`) and divisions checked.
pub fn try_plane_grid(centre: Vec3, half: f32, n: u32) -> Result<Mesh> {
    check_point("plane", "centre", centre)?;
    check_size("plane", "size", 2.0 * half)?;
    check_divisions("plane", "divisions", n, 1)?;
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let x = -half + 2.0 * half * i as f32 / n as f32;
            let z = -half + 2.0 * half * j as f32 / n as f32;
            positions.push(centre + Vec3::new(x, 0.0, z));
        }
    }
    let mut triangles = Vec::new();
    let idx = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            triangles.push([a, c, b]);
            triangles.push([a, d, c]);
        }
    }
    finish("plane", positions, triangles)
}

/// A quad grid `origin + s·u + t·v` (s, t in [0, 1]) of `n × n` quads whose faces point along
/// `u × v`; six of them make a closed room.
pub fn quad_grid(origin: Vec3, u: Vec3, v: Vec3, n: u32) -> Mesh {
    expect_valid(try_quad_grid(origin, u, v, n.max(1)))
}

/// [`quad_grid`], its corner, sides and divisions checked.
pub fn try_quad_grid(origin: Vec3, u: Vec3, v: Vec3, n: u32) -> Result<Mesh> {
    check_point("quad grid", "origin", origin)?;
    check_size("quad grid", "side u", u.length())?;
    check_size("quad grid", "side v", v.length())?;
    check_divisions("quad grid", "divisions", n, 1)?;
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            positions.push(origin + u * (i as f32 / n as f32) + v * (j as f32 / n as f32));
        }
    }
    let idx = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            triangles.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            triangles.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    finish("quad grid", positions, triangles)
}

/// The six inward-facing walls of the room `[0, size]` (floor at y = 0 first), `n × n` quads each.
pub fn room(size: Vec3, n: u32) -> Vec<Mesh> {
    let (x, y, z) = (Vec3::X * size.x, Vec3::Y * size.y, Vec3::Z * size.z);
    vec![
        quad_grid(Vec3::ZERO, z, x, n), // floor, facing +y
        quad_grid(y, x, z, n),          // ceiling, facing −y
        quad_grid(Vec3::ZERO, x, y, n), // z = 0 wall, facing +z
        quad_grid(z, y, x, n),          // far z wall, facing −z
        quad_grid(Vec3::ZERO, y, z, n), // x = 0 wall, facing +x
        quad_grid(x, z, y, n),          // far x wall, facing −x
    ]
}

/// A UV sphere with `stacks × slices` quads (at least 2 × 3), normals outwards.
pub fn uv_sphere(centre: Vec3, radius: f32, stacks: u32, slices: u32) -> Mesh {
    expect_valid(try_uv_sphere(centre, radius, stacks.max(2), slices.max(3)))
}

/// [`uv_sphere`], its radius and divisions checked.
pub fn try_uv_sphere(centre: Vec3, radius: f32, stacks: u32, slices: u32) -> Result<Mesh> {
    check_point("sphere", "centre", centre)?;
    check_size("sphere", "radius", radius)?;
    check_divisions("sphere", "stacks", stacks, 2)?;
    check_divisions("sphere", "slices", slices, 3)?;
    let mut positions = Vec::new();
    for j in 0..=stacks {
        let theta = std::f32::consts::PI * j as f32 / stacks as f32;
        for i in 0..slices {
            let phi = 2.0 * std::f32::consts::PI * i as f32 / slices as f32;
            let d = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            positions.push(centre + d * radius);
        }
    }
    let mut triangles = Vec::new();
    let idx = |i: u32, j: u32| j * slices + i % slices;
    for j in 0..stacks {
        for i in 0..slices {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            if j != 0 {
                triangles.push([a, b, d]);
            }
            if j != stacks - 1 {
                triangles.push([b, c, d]);
            }
        }
    }
    // Pole rows collapse to points: their degenerate triangles are dropped by `from_parts`
    // and the duplicate pole vertices stay unused.
    finish("sphere", positions, triangles)
}

/// The six faces of the box `[lo, hi]`: facing out, four vertices each (flat normals); with
/// `inward`, facing in, on eight shared corners (see the body for why).
pub fn box_mesh(lo: Vec3, hi: Vec3, inward: bool) -> Mesh {
    expect_valid(try_box_mesh(lo, hi, inward))
}

/// [`box_mesh`], its corners and extents checked.
pub fn try_box_mesh(lo: Vec3, hi: Vec3, inward: bool) -> Result<Mesh> {
    check_point("box", "lower corner", lo)?;
    check_point("box", "upper corner", hi)?;
    let size = hi - lo;
    for (k, axis) in ["size x", "size y", "size z"].iter().enumerate() {
        check_size("box", axis, size[k])?;
    }
    let c = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let corner = |k: u32| c(k & 1 != 0, k & 2 != 0, k & 4 != 0);
    // Each face as a quad wound counter-clockwise seen from outside. Seen from outside (a crate),
    // each face has its own four vertices: the faces meet at convex creases, so each keeps its
    // flat normal (shared corners would average three faces' normals, tilting them up to 55° off
    // every face, which image-space methods read as geometry: BENCHMARKS, "Conformance matrix",
    // the screen cell). Seen from inside (a room), every edge is a concave crease, where a
    // receiver on one face at the crease would look straight out through the neighbouring face:
    // there the eight corners are shared, and their averaged normals point into the room.
    let quads = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    let mut positions: Vec<Vec3> = if inward {
        (0..8).map(corner).collect()
    } else {
        Vec::with_capacity(24)
    };
    let mut triangles = Vec::new();
    for q in quads {
        let q = if inward {
            q
        } else {
            let b = positions.len() as u32;
            positions.extend(q.map(corner));
            [b, b + 1, b + 2, b + 3]
        };
        let (t1, t2) = ([q[0], q[1], q[2]], [q[0], q[2], q[3]]);
        for t in [t1, t2] {
            triangles.push(if inward { [t[0], t[2], t[1]] } else { t });
        }
    }
    finish("box", positions, triangles)
}

/// A closed cylindrical well: a disc floor at `y = 0` of radius `r` and a wall up to `y = depth`,
/// open at the top, normals to the inside. `segments` around (at least 3).
pub fn well(r: f32, depth: f32, segments: u32) -> Mesh {
    expect_valid(try_well(r, depth, segments.max(3)))
}

/// [`well`], its sizes and segments checked.
pub fn try_well(r: f32, depth: f32, segments: u32) -> Result<Mesh> {
    check_size("well", "radius", r)?;
    check_size("well", "depth", depth)?;
    check_divisions("well", "segments", segments, 3)?;
    let s = segments;
    let mut positions = vec![Vec3::ZERO];
    for k in 0..s {
        let phi = 2.0 * std::f32::consts::PI * k as f32 / s as f32;
        positions.push(Vec3::new(r * phi.cos(), 0.0, r * phi.sin()));
    }
    for k in 0..s {
        let phi = 2.0 * std::f32::consts::PI * k as f32 / s as f32;
        positions.push(Vec3::new(r * phi.cos(), depth, r * phi.sin()));
    }
    let mut triangles = Vec::new();
    for k in 0..s {
        let (a, b) = (1 + k, 1 + (k + 1) % s);
        triangles.push([0, b, a]); // floor, facing +y
        let (ta, tb) = (a + s, b + s);
        triangles.push([a, b, tb]); // wall, facing the axis
        triangles.push([a, tb, ta]);
    }
    finish("well", positions, triangles)
}

/// The mesh, or why it cannot be made: with checked sizes the only failure left is a shape
/// too small for its position (every face collapsing in f32 far from the origin), or vertices
/// beyond the coordinate limit.
fn finish(shape: &str, positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Mesh> {
    Mesh::from_parts(positions, triangles, None, None)
        .map(|(mesh, _)| mesh)
        .map_err(|e| Error::parameter(format!("{shape}: {}", e.message)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_have_the_expected_areas_and_orientation() {
        let p = plane_grid(Vec3::ZERO, 1.0, 4);
        let area: f32 = (0..p.triangles.len()).map(|t| p.triangle_area(t)).sum();
        assert!((area - 4.0).abs() < 1e-5);
        assert!(p.normals.iter().all(|n| (n.y - 1.0).abs() < 1e-6));

        let s = uv_sphere(Vec3::ZERO, 1.0, 64, 128);
        let area: f32 = (0..s.triangles.len()).map(|t| s.triangle_area(t)).sum();
        assert!((area - 4.0 * std::f32::consts::PI).abs() < 0.01, "{area}");
        let used = s.used_vertices();
        assert!(s
            .positions
            .iter()
            .zip(&s.normals)
            .zip(&used)
            .filter(|(_, &u)| u)
            .all(|((p, n), _)| n.dot(*p) > 0.99));

        let b = box_mesh(Vec3::ZERO, Vec3::ONE, false);
        for t in &b.triangles {
            let [p0, p1, p2] = t.map(|i| b.positions[i as usize]);
            let n = (p1 - p0).cross(p2 - p0);
            assert!(
                n.dot((p0 + p1 + p2) / 3.0 - Vec3::splat(0.5)) > 0.0,
                "box face points inwards"
            );
        }
        let w = well(1.0, 2.0, 16);
        assert!((w.normals[0].y - 1.0).abs() < 1e-6);
    }

    #[test]
    fn bad_sizes_are_refused_with_the_shape_and_parameter() {
        let msg = |m: Result<Mesh>| m.unwrap_err().message;
        // These used to panic ("procedural meshes are valid").
        let e = msg(try_box_mesh(Vec3::ZERO, Vec3::splat(1e-30), false));
        assert_eq!(e, "box: size x 1e-30 is below the smallest size 1e-7");
        let e = msg(try_uv_sphere(Vec3::ZERO, 1e-20, 24, 48));
        assert!(e.starts_with("sphere: radius 1e-20 is below"), "{e}");
        let e = msg(try_plane_grid(Vec3::ZERO, 0.5e38, 16));
        assert_eq!(e, "plane: size 1e38 is above the largest coordinate 1e9");
        for (r, want) in [
            (f32::NAN, "is not finite"),
            (f32::INFINITY, "is not finite"),
            (0.0, "must be positive"),
            (-1.0, "must be positive"),
        ] {
            let e = msg(try_uv_sphere(Vec3::ZERO, r, 8, 16));
            assert!(e.contains(want), "{r}: {e}");
        }
        let e = msg(try_uv_sphere(Vec3::ZERO, 1.0, 8, 1 << 20));
        assert!(
            e.contains("sphere: slices 1048576 is not in 3..=4096"),
            "{e}"
        );
        let e = msg(try_plane_grid(Vec3::ZERO, 1.0, 70_000));
        assert!(e.contains("plane: divisions 70000"), "{e}");
        let e = msg(try_box_mesh(Vec3::NAN, Vec3::ONE, false));
        assert!(e.contains("box: lower corner"), "{e}");
        let e = msg(try_well(1.0, 0.0, 8));
        assert!(e.contains("well: depth 0.0 must be positive"), "{e}");
        let e = msg(try_quad_grid(Vec3::ZERO, Vec3::X, Vec3::ZERO, 2));
        assert!(e.contains("quad grid: side v 0.0 must"), "{e}");
        // A tiny shape far from the origin collapses in f32: an error, not a panic.
        let e = msg(try_uv_sphere(Vec3::splat(1e8), 1e-6, 8, 16));
        assert!(e.starts_with("sphere: "), "{e}");
        // Near the extremes of the supported sizes, every face keeps its area.
        for size in [MIN_SIZE, 1e-6, 1e6, MAX_COORDINATE] {
            let s = try_uv_sphere(Vec3::ZERO, size, 24, 48).unwrap();
            assert_eq!(s.triangles.len(), 2 * 24 * 48 - 2 * 48, "{size}");
            let b = try_box_mesh(Vec3::ZERO, Vec3::splat(size), false).unwrap();
            assert_eq!(b.triangles.len(), 12, "{size}");
            let p = try_plane_grid(Vec3::ZERO, size * 0.5, 16).unwrap();
            assert_eq!(p.triangles.len(), 2 * 16 * 16, "{size}");
        }
    }
}
