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
//! `max_distance` D (eq. 1's bound): the part of the plane within D of a receiver at height h
//! is the disc of radius √(D² − h²) about the receiver's foot, so each triangle is first clipped
//! to that disc — exactly what bounded rays see. The disc is taken as a regular polygon of
//! [`DISC_SIDES`] sides with the disc's area (the rim's error is of order (2π/N)² of the thin
//! ring it moves, far below any method's tolerance); triangles wholly inside the disc are not
//! clipped, and triangles wholly outside are skipped.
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

/// Sides of the polygon that stands for the disc of the plane within `max_distance`.
pub const DISC_SIDES: usize = 128;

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
    /// within `max_distance` of `p` cover (eq. 1's occlusion by this object alone; pass
    /// `f32::INFINITY` for no bound).
    pub fn occlusion(&self, p: Vec3, n: Vec3, max_distance: f32) -> f32 {
        let (p, n) = (p.as_dvec3(), n.as_dvec3());
        let height = self.normal.dot(p) - self.offset;
        // In the plane (to its flatness): edge-on, nothing seen.
        if height.abs() <= 1e-12 * (1.0 + p.abs().max_element()) {
            return 0.0;
        }
        let disc = if max_distance.is_finite() {
            let d = max_distance as f64;
            if height.abs() >= d {
                return 0.0;
            }
            Some(Disc::new(
                self.normal,
                p - self.normal * height,
                (d * d - height * height).sqrt(),
            ))
        } else {
            None
        };
        // This runs per receiver and occluder: the clipping buffers are the thread's, kept
        // between calls, rather than allocated on each.
        CLIP_BUFFERS.with_borrow_mut(|(polygon, scratch)| {
            let mut total = 0.0;
            for t in &self.triangles {
                polygon.clear();
                polygon.extend_from_slice(t);
                if let Some(disc) = &disc {
                    if !disc.clip(polygon, scratch) {
                        continue;
                    }
                }
                // Relative to the receiver, then against its horizon n·x ≥ 0.
                for q in polygon.iter_mut() {
                    *q -= p;
                }
                clip_half_space(polygon, n, 0.0, scratch);
                if scratch.len() >= 3 {
                    total += lambert(scratch, n).abs();
                }
            }
            total.clamp(0.0, 1.0) as f32
        })
    }
}

thread_local! {
    /// A polygon being clipped and the clipper's output, per thread.
    static CLIP_BUFFERS: std::cell::RefCell<(Vec<DVec3>, Vec<DVec3>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// The plane's disc within reach of a receiver, as a regular polygon of the disc's area.
struct Disc {
    centre: DVec3,
    radius: f64,
    /// The polygon's edge planes: outward unit normal m and offset, inside where m·x ≤ offset.
    edges: Vec<(DVec3, f64)>,
}

impl Disc {
    fn new(normal: DVec3, centre: DVec3, radius: f64) -> Disc {
        let (u, v) = normal.any_orthonormal_pair();
        let step = std::f64::consts::TAU / DISC_SIDES as f64;
        // The apothem that gives the polygon the disc's area: N a² tan(π/N) = π r².
        let apothem = radius * (step / 2.0 / (step / 2.0).tan()).sqrt();
        let edges = (0..DISC_SIDES)
            .map(|k| {
                let a = (k as f64 + 0.5) * step;
                let m = u * a.cos() + v * a.sin();
                (m, m.dot(centre) + apothem)
            })
            .collect();
        // Circumradius, for the quick in/out tests below.
        let radius = apothem / (step / 2.0).cos();
        Disc {
            centre,
            radius,
            edges,
        }
    }

    /// Clips `polygon` (in the plane) to the disc polygon; false when nothing is left.
    fn clip(&self, polygon: &mut Vec<DVec3>, scratch: &mut Vec<DVec3>) -> bool {
        let dist = |q: &DVec3| q.distance(self.centre);
        // Wholly inside the inscribed circle of the polygon: nothing to clip.
        let inner = self.radius * (std::f64::consts::PI / DISC_SIDES as f64).cos();
        if polygon.iter().all(|q| dist(q) <= inner) {
            return true;
        }
        // A triangle's nearest point to the centre is farther than the circumradius: gone.
        if segment_set_distance(polygon, self.centre) > self.radius {
            return false;
        }
        for &(m, offset) in &self.edges {
            // Keep m·x ≤ offset, i.e. (−m)·x ≥ −offset.
            clip_half_space(polygon, -m, -offset, scratch);
            std::mem::swap(polygon, scratch);
            if polygon.len() < 3 {
                return false;
            }
        }
        true
    }
}

/// Distance from `c` to the convex polygon `poly` (in its plane, with `c` in that plane too):
/// zero inside, else the distance to its nearest edge.
fn segment_set_distance(poly: &[DVec3], c: DVec3) -> f64 {
    let k = poly.len();
    let normal = (poly[1] - poly[0]).cross(poly[2] - poly[0]);
    let inside = (0..k).all(|i| {
        let (a, b) = (poly[i], poly[(i + 1) % k]);
        (b - a).cross(c - a).dot(normal) >= 0.0
    });
    if inside {
        return 0.0;
    }
    (0..k)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % k]);
            let ab = b - a;
            let t = ((c - a).dot(ab) / ab.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
            (a + ab * t).distance(c)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Sutherland–Hodgman: the part of `poly` where `m·x ≥ offset`, into `out`.
fn clip_half_space(poly: &[DVec3], m: DVec3, offset: f64, out: &mut Vec<DVec3>) {
    out.clear();
    let k = poly.len();
    for i in 0..k {
        let (a, b) = (poly[i], poly[(i + 1) % k]);
        let (ha, hb) = (m.dot(a) - offset, m.dot(b) - offset);
        if ha >= 0.0 {
            out.push(a);
        }
        if (ha >= 0.0) != (hb >= 0.0) {
            out.push(a + (b - a) * (ha / (ha - hb)));
        }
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
