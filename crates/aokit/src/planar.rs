//! Planar occluders in closed form: a ground, a wall or a table top occludes by the exact
//! cosine-weighted solid angle of its polygon clipped to the receiver's hemisphere.
//!
//! The object-space methods (AO fields, proximity grids) store an occluder's occlusion in a cube
//! map or voxel grid scaled to the occluder's size; for a plane that is as large as the scene the
//! resolution is far too coarse where objects stand on it (BENCHMARKS, "Conformance matrix"). A planar object needs no table: the form factor from a
//! differential area at the receiver (normal n) to a polygon with vertices vᵢ relative to it is
//! Lambert's formula,
//!
//! `F = 1/(2π) · Σᵢ θᵢ · n · (vᵢ × vᵢ₊₁)/|vᵢ × vᵢ₊₁|`, with θᵢ the angle between vᵢ and vᵢ₊₁,
//!
//! and the cosine-weighted occluded share of eq. 1 is exactly `|F|` once the polygon is clipped
//! to the receiver's hemisphere (n·x ≥ 0). Each triangle is clipped and summed on its own (the
//! triangles of one plane do not overlap as seen from any point), in f64; both sides of the plane
//! occlude, as they do for the reference's rays. Cost: O(triangles) per receiver and occluder.
//!
//! Detection: an object is planar when every vertex lies within 1e-5 of its bounding-box
//! diagonal of the plane through its area-weighted centroid with the area-weighted normal
//! (triangles wound either way). Receivers in the plane itself see it edge-on: 0.

use crate::mesh::Mesh;
use glam::{DVec3, Vec3};

/// A planar object's triangles, ready for Lambert's formula.
#[derive(Debug, Clone)]
pub struct PlanarOccluder {
    triangles: Vec<[DVec3; 3]>,
    /// Unit normal and offset of the plane: `normal · x = offset`.
    normal: DVec3,
    offset: f64,
}

/// How far from its plane a vertex may lie, as a share of the object's bounding-box diagonal.
const FLATNESS: f64 = 1e-5;

impl PlanarOccluder {
    /// The mesh as a planar occluder, when all of it lies in one plane.
    pub fn detect(mesh: &Mesh) -> Option<PlanarOccluder> {
        let (lo, hi) = mesh.bounds();
        let diagonal = (hi - lo).as_dvec3().length();
        if mesh.triangles.is_empty() || diagonal.is_nan() || diagonal <= 0.0 {
            return None;
        }
        let corners = |t: &[u32; 3]| t.map(|i| mesh.positions[i as usize].as_dvec3());
        // The largest triangle's normal orients the others, so that opposite windings add up.
        let (mut reference, mut best) = (DVec3::ZERO, 0.0);
        for t in &mesh.triangles {
            let [a, b, c] = corners(t);
            let n = (b - a).cross(c - a);
            if n.length_squared() > best {
                (reference, best) = (n, n.length_squared());
            }
        }
        let (mut normal, mut centroid, mut area) = (DVec3::ZERO, DVec3::ZERO, 0.0);
        for t in &mesh.triangles {
            let [a, b, c] = corners(t);
            let n = (b - a).cross(c - a);
            let w = n.length();
            normal += if n.dot(reference) < 0.0 { -n } else { n };
            centroid += (a + b + c) / 3.0 * w;
            area += w;
        }
        let normal = normal.normalize_or_zero();
        if normal == DVec3::ZERO || area <= 0.0 {
            return None;
        }
        let offset = normal.dot(centroid / area);
        let flat = mesh
            .positions
            .iter()
            .all(|p| (normal.dot(p.as_dvec3()) - offset).abs() <= FLATNESS * diagonal);
        flat.then(|| PlanarOccluder {
            triangles: mesh.triangles.iter().map(corners).collect(),
            normal,
            offset,
        })
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.triangles.len() * std::mem::size_of::<[DVec3; 3]>()
    }

    /// The cosine-weighted share of the hemisphere about `n` at `p` that the plane's triangles
    /// cover (eq. 1's occlusion by this object alone).
    pub fn occlusion(&self, p: Vec3, n: Vec3) -> f32 {
        let (p, n) = (p.as_dvec3(), n.as_dvec3());
        // In the plane (to its flatness): edge-on, nothing seen.
        if (self.normal.dot(p) - self.offset).abs() <= 1e-12 * (1.0 + p.abs().max_element()) {
            return 0.0;
        }
        let mut total = 0.0;
        let mut clipped = [DVec3::ZERO; 4];
        for t in &self.triangles {
            let v = t.map(|q| q - p);
            let h = v.map(|q| q.dot(n));
            if h.iter().all(|&x| x <= 0.0) {
                continue; // wholly below the horizon
            }
            // Sutherland–Hodgman against n·x ≥ 0: a triangle becomes at most a quadrilateral.
            let mut k = 0;
            for i in 0..3 {
                let j = (i + 1) % 3;
                if h[i] >= 0.0 {
                    clipped[k] = v[i];
                    k += 1;
                }
                if (h[i] >= 0.0) != (h[j] >= 0.0) {
                    let s = h[i] / (h[i] - h[j]);
                    clipped[k] = v[i] + (v[j] - v[i]) * s;
                    k += 1;
                }
            }
            total += lambert(&clipped[..k], n).abs();
        }
        total.clamp(0.0, 1.0) as f32
    }
}

/// Lambert's form factor of the polygon `v` (relative to the receiver) for normal `n`, signed
/// by the polygon's winding.
fn lambert(v: &[DVec3], n: DVec3) -> f64 {
    let mut sum = 0.0;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[(i + 1) % v.len()]);
        let c = a.cross(b);
        let s = c.length();
        if s == 0.0 {
            continue; // a zero-length edge, or one through the receiver: no solid angle
        }
        let theta = s.atan2(a.dot(b));
        sum += theta * n.dot(c) / s;
    }
    sum / (2.0 * std::f64::consts::PI)
}
