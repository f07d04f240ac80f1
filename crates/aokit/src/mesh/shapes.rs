//! Procedural meshes for scenes with closed-form answers, tests and the demo.
//! All are y-up and wound counter-clockwise seen from outside (or from the open side).

use super::Mesh;
use glam::Vec3;

/// A square grid in the plane `y = centre.y`, facing +y, `2·half` wide, `n × n` quads.
pub fn plane_grid(centre: Vec3, half: f32, n: u32) -> Mesh {
    let n = n.max(1);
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
    finish(positions, triangles)
}

/// A quad grid `origin + s·u + t·v` (s, t in [0, 1]) of `n × n` quads whose faces point along
/// `u × v`; six of them make a closed room.
pub fn quad_grid(origin: Vec3, u: Vec3, v: Vec3, n: u32) -> Mesh {
    let n = n.max(1);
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
    finish(positions, triangles)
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

/// A UV sphere with `stacks × slices` quads, normals outwards.
pub fn uv_sphere(centre: Vec3, radius: f32, stacks: u32, slices: u32) -> Mesh {
    let (stacks, slices) = (stacks.max(2), slices.max(3));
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
    finish(positions, triangles)
}

/// The six faces of the box `[lo, hi]`; `inward` turns the normals to the inside.
pub fn box_mesh(lo: Vec3, hi: Vec3, inward: bool) -> Mesh {
    let c = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let positions: Vec<Vec3> = (0..8)
        .map(|k| c(k & 1 != 0, k & 2 != 0, k & 4 != 0))
        .collect();
    // Each face as a quad wound counter-clockwise seen from outside.
    let quads = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    let mut triangles = Vec::new();
    for q in quads {
        let (t1, t2) = ([q[0], q[1], q[2]], [q[0], q[2], q[3]]);
        for t in [t1, t2] {
            triangles.push(if inward { [t[0], t[2], t[1]] } else { t });
        }
    }
    // Corner normals of a box are meaningless for AO; callers evaluate at points.
    finish(positions, triangles)
}

/// A closed cylindrical well: a disc floor at `y = 0` of radius `r` and a wall up to `y = depth`,
/// open at the top, normals to the inside. `segments` around.
pub fn well(r: f32, depth: f32, segments: u32) -> Mesh {
    let s = segments.max(3);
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
    finish(positions, triangles)
}

fn finish(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Mesh {
    Mesh::from_parts(positions, triangles, None, None)
        .expect("procedural meshes are valid")
        .0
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
}
