//! Convex polyhedra in closed form: a box, a crate, a slab, a prism occludes by the exact
//! cosine-weighted solid angle of its faces, as a plane does ([`crate::planar`]).
//!
//! The object-space methods store an occluder's occlusion as a spherical cap (fields) or a cap
//! per voxel (grids). A cap is round; a box seen from beside one of its faces covers a quarter
//! of the sphere bounded by straight edges, and the cap of the same solid angle reaches well
//! above the box's top edge, where the cosine weight is largest: on the contact scene at t = 2 s
//! the bunny's flank next to the crate read 0.12 darker than ray tracing (fields), the scene's
//! largest errors (BENCHMARKS, "Objects on a ground that occludes"). A convex polyhedron needs
//! no cap: seen from a point outside it, the faces that face the point (the point lies on
//! their outer side) cover exactly the polyhedron's silhouette, without overlap, so its
//! occlusion is the sum of Lambert's formula over them; seen from inside (an object that
//! pierces it, or a room's closed shell), every direction meets exactly one face and the sum
//! runs over all of them. Each face is a [`PlanarOccluder`] (hemisphere clipping, the disc of
//! `max_distance`, both sides), so both cases and both bounds are the plane's own closed form.
//!
//! Detection: corners welded within the tolerance below (a box exported with flat normals has
//! four vertices per corner), each triangle kept once (double-sided exports), those left
//! without area dropped; then the surface must be closed (every edge shared by exactly two
//! triangles) and one sphere-like sheet (V − E + F = 2), of at most [`MAX_TRIANGLES`]
//! triangles, with every corner behind the plane of every face (outward being away from the
//! corners' centroid) and each face's triangles adding up to the convex polygon of its corners
//! (a face covered twice is refused). The tolerance is `planar::FLATNESS` (1e-5) of the
//! diagonal of the corners in use plus four f32 roundings of their coordinates (a box turned
//! and moved far from the origin stays a box). Anything else — open boxes, T-junctions, a
//! dent, an L-shaped block, a finely tessellated ball — keeps its field or grid. The bound on
//! triangles keeps the cost per receiver near a plane's (Lambert's formula per facing
//! triangle): a ball of 2,304 triangles would cost a thousand per receiver, and a ball is what
//! a cap describes exactly.

use crate::mesh::Mesh;
use crate::planar::{PlanarOccluder, FLATNESS};
use glam::{DVec3, Vec3};
use std::collections::{HashMap, HashSet};

/// Convex polyhedra of more triangles keep their field or grid.
pub const MAX_TRIANGLES: usize = 64;

/// A closed convex polyhedron, face by face.
#[derive(Debug, Clone)]
pub struct ConvexOccluder {
    faces: Vec<Face>,
    /// The polyhedron's corners.
    corners: Vec<DVec3>,
    /// A bounding sphere, for the quick tests against `max_distance` and caps.
    centre: DVec3,
    radius: f64,
}

#[derive(Debug, Clone)]
struct Face {
    plane: PlanarOccluder,
    /// Outward unit normal and offset: the polyhedron lies where `normal · x ≤ offset`.
    normal: DVec3,
    offset: f64,
}

impl ConvexOccluder {
    /// The mesh as a convex occluder, when it is the closed surface of a convex polyhedron of
    /// at most [`MAX_TRIANGLES`] triangles.
    pub fn detect(mesh: &Mesh) -> Option<ConvexOccluder> {
        if mesh.triangles.len() < 4 || mesh.triangles.len() > 2 * MAX_TRIANGLES {
            return None;
        }
        // The bounds of the corners in use (a stray unused vertex must not widen the tolerance).
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for &i in mesh.triangles.iter().flatten() {
            let p = mesh.positions[i as usize];
            (lo, hi) = (lo.min(p), hi.max(p));
        }
        let diagonal = (hi - lo).as_dvec3().length();
        if !diagonal.is_finite() || diagonal <= 0.0 {
            return None;
        }
        // The shape's own share, plus a few roundings of its coordinates: a box turned and
        // moved far from the origin in f32 bends each face by about one.
        let magnitude = lo.abs().max(hi.abs()).max_element() as f64;
        let tolerance = FLATNESS * diagonal + 4.0 * f32::EPSILON as f64 * magnitude;
        // Weld corners that lie within the tolerance of each other (a box exported with flat
        // normals has four vertices per corner; a generated ball's seam may differ in the last
        // bits). Few corners: a linear search each.
        let mut corners: Vec<DVec3> = Vec::new();
        let mut id_of = |p: Vec3| {
            let p = p.as_dvec3();
            match corners.iter().position(|c| c.distance(p) <= tolerance) {
                Some(i) => i as u32,
                None => {
                    corners.push(p);
                    corners.len() as u32 - 1
                }
            }
        };
        let welded: Vec<[u32; 3]> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| id_of(mesh.positions[i as usize])))
            .collect();
        let mut seen = HashSet::new();
        let triangles: Vec<[u32; 3]> = welded
            .into_iter()
            .filter(|t| {
                let [a, b, c] = t.map(|i| corners[i as usize]);
                let mut key = *t;
                key.sort_unstable();
                (b - a).cross(c - a).length_squared() > 0.0 && seen.insert(key)
            })
            .collect();
        if triangles.len() < 4 || triangles.len() > MAX_TRIANGLES {
            return None;
        }
        // Closed: every edge shared by exactly two triangles.
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        if edges.values().any(|&n| n != 2) {
            return None;
        }
        let used: Vec<u32> = {
            let mut v: Vec<u32> = triangles.iter().flatten().copied().collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        // One sphere-like surface (V − E + F = 2): a closed flat piece inside a face, whose
        // triangles cover that face twice, makes it 4.
        if used.len() + triangles.len() != edges.len() + 2 {
            return None;
        }
        let centroid = used.iter().map(|&i| corners[i as usize]).sum::<DVec3>() / used.len() as f64;
        // Faces: triangles grouped by their outward plane.
        let mut groups: Vec<(DVec3, f64, Vec<[DVec3; 3]>)> = Vec::new();
        for t in &triangles {
            let [a, b, c] = t.map(|i| corners[i as usize]);
            let mut normal = (b - a).cross(c - a).normalize();
            if normal.dot(a - centroid) < 0.0 {
                normal = -normal;
            }
            let offset = normal.dot(a);
            // The centroid in a triangle's plane: a flat object (planes are found before this).
            if offset - normal.dot(centroid) <= tolerance {
                return None;
            }
            match groups.iter_mut().find(|(n, o, _)| {
                // Facing the same way, every corner in the face's plane. (Offsets alone
                // would not do far from the origin: there they magnify a rounding's tilt.)
                n.dot(normal) > 0.9 && [a, b, c].iter().all(|q| (n.dot(*q) - o).abs() <= tolerance)
            }) {
                Some((_, _, members)) => members.push([a, b, c]),
                None => groups.push((normal, offset, vec![[a, b, c]])),
            }
        }
        // Convex: every vertex behind every face.
        let convex = groups.iter().all(|(normal, offset, _)| {
            used.iter()
                .all(|&i| normal.dot(corners[i as usize]) - offset <= tolerance)
        });
        if !convex {
            return None;
        }
        // Each face's triangles tile the convex polygon of its corners once: their areas add up
        // to the polygon's.
        let tiles_once = groups.iter().all(|(normal, _, members)| {
            let area: f64 = members
                .iter()
                .map(|[a, b, c]| (b - a).cross(c - a).length() / 2.0)
                .sum();
            let points: Vec<DVec3> = members.iter().flatten().copied().collect();
            (area - hull_area(&points, *normal)).abs() <= 1e-6 * area + tolerance * diagonal
        });
        if !tiles_once {
            return None;
        }
        let radius = used
            .iter()
            .map(|&i| corners[i as usize].distance(centroid))
            .fold(0.0, f64::max);
        let faces = groups
            .into_iter()
            .map(|(normal, offset, members)| Face {
                plane: PlanarOccluder::in_plane(members, normal, offset),
                normal,
                offset,
            })
            .collect();
        Some(ConvexOccluder {
            faces,
            corners: used.iter().map(|&i| corners[i as usize]).collect(),
            centre: centroid,
            radius,
        })
    }

    /// A cap of directions from `p` that holds the whole polyhedron: its unit axis and the
    /// sine of its half-angle. The polyhedron lies in the cone of its corners' directions, and
    /// so in any circular cone that holds them; that about their mean direction is taken, and
    /// refused (`None`) where it would be near a hemisphere or wider (from inside, or close
    /// to a large face).
    pub fn cone(&self, p: DVec3) -> Option<(DVec3, f64)> {
        let axis = self
            .corners
            .iter()
            .map(|&c| (c - p).normalize_or_zero())
            .sum::<DVec3>()
            .normalize_or_zero();
        if axis == DVec3::ZERO {
            return None;
        }
        let cos_min = self
            .corners
            .iter()
            .map(|&c| axis.dot((c - p).normalize_or_zero()))
            .fold(1.0, f64::min);
        // Past 80° a hemisphere's own quadrature does as well.
        if cos_min < 0.17 {
            return None;
        }
        // Widened by a hair, so that rounding keeps the corners inside.
        let sin_half = ((1.0 - cos_min * cos_min).max(0.0).sqrt() * (1.0 + 1e-9) + 1e-12).min(1.0);
        Some((axis, sin_half))
    }

    /// Faces (planes of coplanar triangles).
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.faces
            .iter()
            .map(|f| std::mem::size_of::<Face>() + f.plane.memory_bytes())
            .sum::<usize>()
            + self.corners.len() * std::mem::size_of::<DVec3>()
    }

    /// Whether `p` lies inside the polyhedron or on its surface.
    /// Where a receiver at `p` with unit normal `n` sees the polyhedron from: off its own
    /// surface along `n`, then in front of each face whose plane passes through that point
    /// over the face (a ground's vertex at a crate's foot), as [`PlanarOccluder::eye`] does.
    pub fn eye(&self, p: DVec3, n: DVec3) -> DVec3 {
        let Some(first) = self.faces.first() else {
            return p;
        };
        let d = first.plane.contact_offset(p, 2.0 * self.radius);
        self.faces
            .iter()
            .fold(p + n * d, |q, f| f.plane.clear_of(q, f.normal, d))
    }

    fn inside(&self, p: DVec3) -> bool {
        self.faces.iter().all(|f| f.normal.dot(p) <= f.offset)
    }

    /// The cosine-weighted share of the hemisphere about `n` at `p` that the polyhedron's
    /// faces within `max_distance` of `p` cover (`f32::INFINITY` for no bound).
    pub fn occlusion(&self, p: Vec3, n: Vec3, max_distance: f32) -> f32 {
        let q = p.as_dvec3();
        if q.distance(self.centre) - self.radius >= max_distance as f64 {
            return 0.0;
        }
        let inside = self.inside(q);
        let total: f32 = self
            .faces
            .iter()
            .filter(|f| inside || f.normal.dot(q) > f.offset)
            .map(|f| f.plane.occlusion(p, n, max_distance))
            .sum();
        total.clamp(0.0, 1.0)
    }

    /// The rays from `p` along the directions `w₀e₀ + w₁e₁ + w₂e₂` of the orthonormal frame
    /// `frame` against the polyhedron within `reach`; `None` when the cap of directions about
    /// e₀ whose half-angle (at most a right angle) has sine `sin_half` cannot meet it.
    pub fn rays(
        &self,
        p: DVec3,
        frame: [DVec3; 3],
        sin_half: f64,
        reach: f64,
    ) -> Option<ConvexRays<'_>> {
        let to_centre = self.centre - p;
        let distance = to_centre.length();
        if distance - self.radius > reach {
            return None;
        }
        if distance > self.radius {
            // The cap meets the bounding sphere only within its half-angle plus the sphere's
            // angular radius of the cap's axis.
            let spread = sin_half.clamp(0.0, 1.0).asin() + (self.radius / distance).asin();
            let angle = (frame[0].dot(to_centre) / distance).clamp(-1.0, 1.0).acos();
            if spread < std::f64::consts::PI && angle > spread {
                return None;
            }
        }
        Some(ConvexRays {
            occluder: self,
            at: p,
            frame,
            inside: self.inside(p),
            reach,
        })
    }
}

/// One receiver's rays against one convex polyhedron ([`ConvexOccluder::rays`]).
pub struct ConvexRays<'a> {
    occluder: &'a ConvexOccluder,
    at: DVec3,
    frame: [DVec3; 3],
    inside: bool,
    reach: f64,
}

impl ConvexRays<'_> {
    /// Whether the ray of frame coordinates `w` (a unit vector) meets the polyhedron within
    /// reach: the ray clipped by every face's half-space (Cyrus–Beck); from outside it meets
    /// the surface where it enters, from inside where it leaves.
    pub fn blocks(&self, w: DVec3) -> bool {
        let faces = &self.occluder.faces;
        let (mut enter, mut exit) = (0.0f64, f64::INFINITY);
        let mut clip = |along: f64, height: f64| {
            if along < 0.0 {
                enter = enter.max(-height / along);
            } else if along > 0.0 {
                exit = exit.min(-height / along);
            } else if height > 0.0 {
                return false; // parallel to a face it lies outside of
            }
            enter <= exit
        };
        let d = self.frame[0] * w.x + self.frame[1] * w.y + self.frame[2] * w.z;
        for f in faces {
            if !clip(f.normal.dot(d), f.normal.dot(self.at) - f.offset) {
                return false;
            }
        }
        // From a point on the surface, a ray out through the face it lies on leaves at once.
        if self.inside {
            exit > 0.0 && exit <= self.reach
        } else {
            enter <= self.reach
        }
    }
}

/// The area of the convex hull of `points`, which lie in a plane of unit normal `normal`
/// (Andrew's monotone chain in the plane's coordinates).
fn hull_area(points: &[DVec3], normal: DVec3) -> f64 {
    let (u, v) = normal.any_orthonormal_pair();
    let mut flat: Vec<(f64, f64)> = points.iter().map(|p| (u.dot(*p), v.dot(*p))).collect();
    flat.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    flat.dedup();
    if flat.len() < 3 {
        return 0.0;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * flat.len());
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(flat.iter())
        } else {
            Box::new(flat.iter().rev())
        };
        for &p in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    let k = hull.len();
    (0..k)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % k]);
            a.0 * b.1 - a.1 * b.0
        })
        .sum::<f64>()
        .abs()
        / 2.0
}
