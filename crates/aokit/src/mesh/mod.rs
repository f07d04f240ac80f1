//! Indexed triangle meshes: positions, one normal per position, triangles, optional UVs.
//!
//! A [`Mesh`] keeps one entry per *input position*, in input order, so that per-vertex results
//! line up with the file they came from. Vertices that no face uses stay in the mesh; they are
//! counted in [`MeshStats::unused_vertices`] and every method gives them visibility 1.

pub mod io;
pub mod shapes;

use crate::error::{Error, Result};
use glam::{Quat, Vec2, Vec3};

/// The largest coordinate magnitude aokit accepts, in scene units, after every transform.
/// Float32 resolves nothing finer than 64 units there, and the products that normals, areas
/// and ray tests form from such coordinates would overflow; readers refuse larger ones.
pub const MAX_COORDINATE: f32 = 1e9;

/// Checks world-space positions against [`MAX_COORDINATE`]: the index and value of the first
/// that is not finite or too large, as a one-line message.
pub fn check_coordinates(positions: &[Vec3]) -> Result<()> {
    match positions
        .iter()
        .enumerate()
        .find_map(|(i, &p)| coordinate_problem(p).map(|m| (i, m)))
    {
        None => Ok(()),
        Some((i, problem)) => Err(Error::format(format!("vertex {i} {problem}"))),
    }
}

/// What is wrong with a position for [`check_coordinates`], if anything: not finite, or beyond
/// [`MAX_COORDINATE`] (as the rest of a message that names the vertex).
pub fn coordinate_problem(p: Vec3) -> Option<String> {
    if !p.is_finite() {
        Some(format!(
            "has a non-finite coordinate ({}, {}, {})",
            p.x, p.y, p.z
        ))
    } else if p.abs().max_element() > MAX_COORDINATE {
        Some(format!(
            "at ({}, {}, {}) lies beyond ±1e9 scene units",
            p.x, p.y, p.z
        ))
    } else {
        None
    }
}

/// Checks that `mesh` placed by `transform` stays within [`MAX_COORDINATE`]: an affine map's
/// image of a box is bounded by the images of its eight corners, so they decide it for every
/// vertex.
pub fn check_placed(mesh: &Mesh, transform: &glam::Affine3A) -> Result<()> {
    let (lo, hi) = mesh.bounds();
    let corners = [0, 1, 2, 3, 4, 5, 6, 7].map(|k| {
        transform.transform_point3(Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        ))
    });
    check_coordinates(&corners)
}

/// An indexed triangle mesh.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    /// One unit normal per position; zero for vertices that no face uses.
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates at each triangle's three corners, when the input has them (corners,
    /// not positions: a position on a UV seam has several). glTF's convention: (0, 0) is the
    /// top-left corner of the image; OBJ and PLY coordinates are flipped in v on reading.
    pub corner_uvs: Option<Vec<[Vec2; 3]>>,
}

/// What was found while building a mesh from raw input.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MeshStats {
    /// Triangles dropped because two corners coincide or the area is zero.
    pub degenerate_triangles: usize,
    /// Positions that no kept triangle references.
    pub unused_vertices: usize,
    /// Polygons with more than three corners, split into fans.
    pub polygons_triangulated: usize,
    /// True when the normals came from the file rather than from the faces.
    pub normals_from_file: bool,
}

impl MeshStats {
    pub fn merge(&mut self, other: &MeshStats) {
        self.degenerate_triangles += other.degenerate_triangles;
        self.unused_vertices += other.unused_vertices;
        self.polygons_triangulated += other.polygons_triangulated;
        self.normals_from_file &= other.normals_from_file;
    }
}

impl Mesh {
    /// The mesh rotated by `q` about the origin (positions and normals; UVs unchanged).
    pub fn rotated(mut self, q: Quat) -> Mesh {
        if q != Quat::IDENTITY {
            for p in &mut self.positions {
                *p = q * *p;
            }
            for n in &mut self.normals {
                *n = (q * *n).normalize_or_zero();
            }
        }
        self
    }

    /// Builds a mesh from raw arrays, checking everything a file can get wrong.
    ///
    /// - positions must be finite; indices must be in range;
    /// - degenerate triangles are dropped and counted;
    /// - `normals`, when given, must have one finite entry per position; zero-length ones are
    ///   replaced by face normals;
    /// - at least one non-degenerate triangle must remain.
    pub fn from_parts(
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        normals: Option<Vec<Vec3>>,
        uvs: Option<Vec<Vec2>>,
    ) -> Result<(Mesh, MeshStats)> {
        let corner_uvs = match uvs {
            None => None,
            Some(uv) => {
                if uv.len() != positions.len() {
                    return Err(Error::format(format!(
                        "{} UVs for {} vertices",
                        uv.len(),
                        positions.len()
                    )));
                }
                if let Some(i) = uv.iter().position(|v| !v.is_finite()) {
                    return Err(Error::format(format!(
                        "texture coordinate {i} is not finite"
                    )));
                }
                // Out-of-range indices are reported below; map them to a dummy UV until then.
                let at = |i: u32| uv.get(i as usize).copied().unwrap_or(Vec2::ZERO);
                Some(triangles.iter().map(|t| t.map(at)).collect())
            }
        };
        Self::from_parts_with_corner_uvs(positions, triangles, normals, corner_uvs)
    }

    /// [`Mesh::from_parts`] with texture coordinates given per triangle corner.
    pub fn from_parts_with_corner_uvs(
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        normals: Option<Vec<Vec3>>,
        corner_uvs: Option<Vec<[Vec2; 3]>>,
    ) -> Result<(Mesh, MeshStats)> {
        if positions.is_empty() {
            return Err(Error::format("no vertices"));
        }
        check_coordinates(&positions)?;
        let n = positions.len();
        if let Some((t, tri)) = triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::format(format!(
                "face {t} references vertex {} but there are only {n} vertices",
                tri.iter().max().unwrap()
            )));
        }
        if let Some(nrm) = &normals {
            if nrm.len() != n {
                return Err(Error::format(format!(
                    "{} normals for {n} vertices",
                    nrm.len()
                )));
            }
            if let Some(i) = nrm.iter().position(|v| !v.is_finite()) {
                return Err(Error::format(format!("normal {i} is not finite")));
            }
        }
        if let Some(uv) = &corner_uvs {
            if uv.len() != triangles.len() {
                return Err(Error::format(format!(
                    "{} UV triples for {} faces",
                    uv.len(),
                    triangles.len()
                )));
            }
            if let Some(i) = uv.iter().position(|c| c.iter().any(|v| !v.is_finite())) {
                return Err(Error::format(format!(
                    "face {i} has a non-finite texture coordinate"
                )));
            }
        }
        if triangles.is_empty() {
            return Err(Error::format("no faces"));
        }
        if triangles.len() > crate::raytrace::MAX_TRIANGLES {
            return Err(Error::format(format!(
                "{} faces: aokit handles at most {}",
                triangles.len(),
                crate::raytrace::MAX_TRIANGLES
            )));
        }

        let mut stats = MeshStats::default();
        let keep: Vec<bool> = triangles
            .iter()
            .map(|t| !is_degenerate(&positions, t))
            .collect();
        stats.degenerate_triangles = keep.iter().filter(|&&k| !k).count();
        let kept: Vec<[u32; 3]> = triangles
            .iter()
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|(t, _)| *t)
            .collect();
        let corner_uvs = corner_uvs.map(|uv| {
            uv.into_iter()
                .zip(&keep)
                .filter(|(_, &k)| k)
                .map(|(c, _)| c)
                .collect()
        });
        if kept.is_empty() {
            // A mesh of micrometre-scale units (1e-12) has faces whose area underflows 32-bit
            // floats: say so, rather than only that the faces have none.
            let (lo, hi) = bounds_of(&positions);
            let size = (hi - lo).max_element();
            if size > 0.0 && size < 1e-9 {
                return Err(Error::format(format!(
                    "every face is degenerate at 32-bit precision: the mesh spans only {size:e} units (scale it up)"
                )));
            }
            return Err(Error::format("every face is degenerate (zero area)"));
        }

        let mut used = vec![false; n];
        for t in &kept {
            for &i in t {
                used[i as usize] = true;
            }
        }
        stats.unused_vertices = used.iter().filter(|&&u| !u).count();

        let face_normals = angle_weighted_normals(&positions, &kept);
        let normals = match normals {
            Some(file) => {
                stats.normals_from_file = true;
                file.into_iter()
                    .zip(&face_normals)
                    .map(|(f, &computed)| f.try_normalize().unwrap_or(computed))
                    .collect()
            }
            None => face_normals,
        };
        let normals = normals
            .into_iter()
            .zip(&used)
            .map(|(nrm, &u)| if u { nrm } else { Vec3::ZERO })
            .collect();
        Ok((
            Mesh {
                positions,
                normals,
                triangles: kept,
                corner_uvs,
            },
            stats,
        ))
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Positions welded by position (meshoptimizer's remap) and the triangles' indices into
    /// them: what the simplifier takes, so that UV or normal seams do not pin it.
    pub fn welded(&self) -> (Vec<[f32; 3]>, Vec<u32>) {
        let points: Vec<[f32; 3]> = self.positions.iter().map(|p| p.to_array()).collect();
        let (unique, remap) = meshopt::generate_vertex_remap(&points, None);
        let welded = meshopt::remap_vertex_buffer(&points, unique, &remap);
        let indices = self
            .triangles
            .iter()
            .flat_map(|t| t.map(|i| remap[i as usize]))
            .collect();
        (welded, indices)
    }

    /// The mesh simplified (meshoptimizer) to about `target_vertices`, welded by position first
    /// so seams do not pin the simplifier, unused vertices dropped and normals recomputed; for
    /// the same shape at several sizes.
    pub fn simplified(&self, target_vertices: usize) -> Result<Mesh> {
        let (welded, indices) = self.welded();
        // A closed surface has about twice as many triangles as vertices.
        let target = (target_vertices * 2).clamp(1, self.triangles.len()) * 3;
        let mut out = meshopt::simplify_decoder(
            &indices,
            &welded,
            target,
            1.0,
            meshopt::SimplifyOptions::None,
            None,
        );
        let mut positions = welded;
        let used = meshopt::optimize_vertex_fetch_in_place(&mut out, &mut positions);
        positions.truncate(used);
        let triangles: Vec<[u32; 3]> = out.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
        let positions: Vec<Vec3> = positions.iter().map(|&p| Vec3::from_array(p)).collect();
        Ok(Mesh::from_parts(positions, triangles, None, None)?.0)
    }

    /// True for each position referenced by at least one triangle.
    pub fn used_vertices(&self) -> Vec<bool> {
        let mut used = vec![false; self.positions.len()];
        for t in &self.triangles {
            for &i in t {
                used[i as usize] = true;
            }
        }
        used
    }

    /// Axis-aligned bounds `(min, max)` of all positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        bounds_of(&self.positions)
    }

    /// Area of triangle `t`.
    pub fn triangle_area(&self, t: usize) -> f32 {
        let [a, b, c] = self.triangles[t].map(|i| self.positions[i as usize]);
        0.5 * (b - a).cross(c - a).length()
    }

    /// Appends `other` (vertex indices shifted); UVs survive only if both meshes have them.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        self.corner_uvs = if self.triangles.is_empty() {
            other.corner_uvs.clone()
        } else {
            match (self.corner_uvs.take(), &other.corner_uvs) {
                (Some(mut a), Some(b)) => {
                    a.extend_from_slice(b);
                    Some(a)
                }
                _ => None,
            }
        };
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }
}

/// Bounds of a point set; `(+inf, -inf)` when it is empty.
pub fn bounds_of(points: &[Vec3]) -> (Vec3, Vec3) {
    points
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

fn is_degenerate(positions: &[Vec3], t: &[u32; 3]) -> bool {
    if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
        return true;
    }
    let [a, b, c] = t.map(|i| positions[i as usize]);
    let cross = (b - a).cross(c - a);
    // Not `== 0`: a cross product that underflows or has no direction gives no plane to hit.
    cross.length_squared().is_nan()
        || cross.length_squared() <= 0.0
        || cross.normalize_or_zero() == Vec3::ZERO
}

/// Vertex normals weighted by the corner angle of each adjacent face (Thürmer & Wüthrich 1998),
/// which unlike area weighting does not depend on how a flat region happens to be tessellated.
/// A vertex whose weighted sum cancels (a fold) falls back to the normal of its first face.
pub fn angle_weighted_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sum = vec![Vec3::ZERO; positions.len()];
    let mut first = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let p = t.map(|i| positions[i as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        for k in 0..3 {
            let e1 = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
            let e2 = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
            let angle = e1.dot(e2).clamp(-1.0, 1.0).acos();
            let v = t[k] as usize;
            sum[v] += n * angle;
            if first[v] == Vec3::ZERO {
                first[v] = n;
            }
        }
    }
    sum.into_iter()
        .zip(first)
        .map(|(s, f)| s.try_normalize().unwrap_or(f))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        (p, t)
    }

    #[test]
    fn tetrahedron_normals_point_outwards() {
        let (p, t) = tetrahedron();
        let (m, stats) = Mesh::from_parts(p, t, None, None).unwrap();
        assert_eq!(stats, MeshStats::default());
        let centre = Vec3::splat(0.25);
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!((n.length() - 1.0).abs() < 1e-6);
            assert!(n.dot(*p - centre) > 0.0);
        }
    }

    #[test]
    fn degenerate_faces_are_dropped_and_unused_vertices_counted() {
        let (mut p, mut t) = tetrahedron();
        p.push(Vec3::splat(5.0)); // referenced by nothing
        t.push([0, 0, 1]); // repeated index
        t.push([0, 1, 1]);
        p.push(Vec3::new(2.0, 0.0, 0.0)); // collinear with 0 and 1
        t.push([0, 1, 5]);
        let (m, stats) = Mesh::from_parts(p, t, None, None).unwrap();
        assert_eq!(m.triangles.len(), 4);
        assert_eq!(stats.degenerate_triangles, 3);
        assert_eq!(stats.unused_vertices, 2);
        assert_eq!(m.normals[4], Vec3::ZERO);
    }

    #[test]
    fn rejects_nan_out_of_range_and_empty() {
        let (mut p, t) = tetrahedron();
        assert!(Mesh::from_parts(p.clone(), vec![[0, 1, 9]], None, None)
            .unwrap_err()
            .message
            .contains("vertex 9"));
        assert!(Mesh::from_parts(p.clone(), vec![], None, None)
            .unwrap_err()
            .message
            .contains("no faces"));
        p[2].y = f32::NAN;
        assert!(Mesh::from_parts(p, t, None, None)
            .unwrap_err()
            .message
            .contains("vertex 2"));
    }

    #[test]
    fn simplified_keeps_the_shape_at_the_size_asked() {
        let sphere = crate::mesh::shapes::uv_sphere(Vec3::ZERO, 1.0, 64, 128);
        let small = sphere.simplified(1000).unwrap();
        let n = small.vertex_count();
        assert!((700..=1300).contains(&n), "{n} vertices for 1000 asked");
        assert!(
            small.used_vertices().iter().all(|&u| u),
            "unused vertices dropped"
        );
        for p in &small.positions {
            assert!((p.length() - 1.0).abs() < 0.02, "on the sphere: {p}");
        }
        // Normals point outwards, as the sphere's.
        for (p, nrm) in small.positions.iter().zip(&small.normals) {
            assert!(p.normalize().dot(*nrm) > 0.9, "{p} {nrm}");
        }
    }
}
