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
//! occlude, as they do for the reference's rays. Cost: O(triangles) per receiver and occluder,
//! so a plane of more than 16 triangles that tiles its region (a ground exported as a grid of
//! quads) is first re-triangulated from its outline by earcut (`outline_triangulation`): the
//! same polygon, its corners the mesh's own, in as few triangles as its outline allows.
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
//! (triangles wound either way, oriented by the largest).
//!
//! Contacts: a receiver is seen from a point just off its surface along its normal, and where
//! that point lies in the plane (a wall's vertex on the ground) over a covered part of it, from
//! just in front of the plane instead ([`PlanarOccluder::eye`]), the convention of the
//! reference's rays (`Bvh::contact_clearance`): the ground then blocks the lower half of the
//! wall vertex's hemisphere, as it does for points just above the ground. A receiver in the
//! plane beside it, or one whose normal points off the plane, sees it as from that point.

use crate::mesh::Mesh;
use glam::{DVec2, DVec3, Vec3};

/// A planar object's triangles, ready for Lambert's formula.
#[derive(Debug, Clone)]
pub struct PlanarOccluder {
    triangles: Vec<[DVec3; 3]>,
    /// Unit normal and offset of the plane: `normal · x = offset`.
    normal: DVec3,
    offset: f64,
    /// Which points of the plane the triangles cover, for rays that meet it.
    coverage: Coverage,
    /// The triangles' extent (their corners' bounding-box diagonal): the scale of the
    /// contact offset.
    extent: f64,
}

/// How far from its plane a vertex may lie, as a share of the object's bounding-box diagonal.
pub(crate) const FLATNESS: f64 = 1e-5;

/// Planes of more triangles are re-triangulated from their outline ([`outline_triangulation`]).
const RETRIANGULATE_ABOVE: usize = 16;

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
        if !flat {
            return None;
        }
        // A triangle given twice (a double-sided export writes each once per winding) covers
        // its area once for the reference's rays, but Lambert's sum would count it twice: each
        // is kept once, by its corners in any order, as the BVH keeps it.
        let mut seen = std::collections::HashSet::new();
        let triangles: Vec<[DVec3; 3]> = mesh
            .triangles
            .iter()
            .filter(|t| {
                let mut key = t.map(|i| {
                    mesh.positions[i as usize]
                        .to_array()
                        .map(|x| (x + 0.0).to_bits())
                });
                key.sort_unstable();
                seen.insert(key)
            })
            .map(corners)
            .collect();
        Some(PlanarOccluder::in_plane(triangles, normal, offset))
    }

    /// The triangles (each given once) of the plane `normal · x = offset` as a planar occluder:
    /// re-triangulated from their outline when there are many, and indexed for rays.
    pub(crate) fn in_plane(
        mut triangles: Vec<[DVec3; 3]>,
        normal: DVec3,
        offset: f64,
    ) -> PlanarOccluder {
        if triangles.len() > RETRIANGULATE_ABOVE {
            if let Some(fewer) = outline_triangulation(&triangles, normal) {
                if fewer.len() * 2 <= triangles.len() {
                    triangles = fewer;
                }
            }
        }
        let coverage = Coverage::new(&triangles, normal);
        let (lo, hi) = triangles.iter().flatten().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &c| (lo.min(c), hi.max(c)),
        );
        PlanarOccluder {
            triangles,
            normal,
            offset,
            coverage,
            extent: (hi - lo).length(),
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.triangles.len() * std::mem::size_of::<[DVec3; 3]>() + self.coverage.memory_bytes()
    }

    /// How far a receiver at `p` is seen from off its surface: f32's rounding of its
    /// coordinates and of the plane's size, as the reference's offset bounds them.
    pub(crate) fn contact_offset(&self, p: DVec3, extent: f64) -> f64 {
        let eps = f32::EPSILON as f64;
        8.0 * eps * p.abs().max_element() + 64.0 * eps * extent
    }

    /// Where a receiver at `p` with unit normal `n` sees the plane from: `p` moved off its own
    /// surface along `n`, then in front of the plane if that point lies in it over a covered
    /// part (see the module header).
    pub fn eye(&self, p: DVec3, n: DVec3) -> DVec3 {
        let d = self.contact_offset(p, self.extent);
        self.clear_of(p + n * d, self.normal, d)
    }

    /// `q` moved to `2·d` in front of the plane (the side `front`, ±its normal) where it lies
    /// within `d / 2` of the plane and its foot is covered; else `q`.
    pub(crate) fn clear_of(&self, q: DVec3, front: DVec3, d: f64) -> DVec3 {
        let height = front.dot(q) - front.dot(self.normal) * self.offset;
        if height.abs() >= 0.5 * d {
            return q;
        }
        let foot = q - front * height;
        let at = DVec2::new(self.coverage.u.dot(foot), self.coverage.v.dot(foot));
        if !self.coverage.contains(at) {
            return q;
        }
        q + front * (2.0 * d - height)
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

    /// The rays from `p` (in the plane's frame) along the directions `w₀e₀ + w₁e₁ + w₂e₂` of
    /// the orthonormal frame `frame` = (e₀, e₁, e₂), against this plane within `reach`
    /// (`f64::INFINITY` for no bound); `None` when the cap of directions about e₀ whose
    /// half-angle has sine `sin_half` holds no direction towards the plane's side.
    pub fn rays(
        &self,
        p: DVec3,
        frame: [DVec3; 3],
        sin_half: f64,
        reach: f64,
    ) -> Option<PlaneRays<'_>> {
        let height = self.normal.dot(p) - self.offset;
        // The unit direction from p straight towards the plane.
        let toward = if height > 0.0 {
            -self.normal
        } else {
            self.normal
        };
        if frame[0].dot(toward) <= -sin_half {
            return None;
        }
        let coords =
            |axis: DVec3| DVec3::new(axis.dot(frame[0]), axis.dot(frame[1]), axis.dot(frame[2]));
        Some(PlaneRays {
            coverage: &self.coverage,
            height,
            along: coords(self.normal),
            u: coords(self.coverage.u),
            v: coords(self.coverage.v),
            origin: DVec2::new(self.coverage.u.dot(p), self.coverage.v.dot(p)),
            reach,
        })
    }
}

/// One receiver's rays against one plane, their directions given by their coordinates in a
/// fixed orthonormal frame ([`PlanarOccluder::rays`]): a few products per ray.
pub struct PlaneRays<'a> {
    coverage: &'a Coverage,
    /// The receiver's signed height over the plane.
    height: f64,
    /// The plane's normal and in-plane axes u, v, in the frame's coordinates.
    along: DVec3,
    u: DVec3,
    v: DVec3,
    /// The receiver's plane coordinates (u·p, v·p).
    origin: DVec2,
    reach: f64,
}

impl PlaneRays<'_> {
    /// Whether the ray of frame coordinates `w` (a unit vector) meets the plane's triangles
    /// within reach. A ray from a point in the plane meets nothing, as
    /// [`PlanarOccluder::occlusion`] sees nothing from there.
    pub fn blocks(&self, w: DVec3) -> bool {
        let along = self.along.dot(w);
        if self.height * along >= 0.0 {
            return false; // parallel to the plane, or going away from it
        }
        let t = -self.height / along;
        t <= self.reach
            && self
                .coverage
                .contains(self.origin + DVec2::new(self.u.dot(w), self.v.dot(w)) * t)
    }
}

/// The points of the plane that its triangles cover: a uniform grid of cells over their
/// bounds in plane coordinates, each cell listing the triangles that overlap it, so that a
/// ray's meeting point is tested against a few triangles rather than all of them.
#[derive(Debug, Clone)]
struct Coverage {
    /// Plane coordinates: (u·x, v·x).
    u: DVec3,
    v: DVec3,
    lo: DVec2,
    /// Cells per unit length along u and v, and cells per side.
    scale: DVec2,
    side: usize,
    /// Triangles in plane coordinates, wound counter-clockwise.
    triangles: Vec<[DVec2; 3]>,
    /// Cell k lists `members[start[k]..start[k + 1]]`.
    start: Vec<u32>,
    members: Vec<u32>,
}

impl Coverage {
    fn new(triangles: &[[DVec3; 3]], normal: DVec3) -> Coverage {
        let (u, v) = normal.any_orthonormal_pair();
        let flat: Vec<[DVec2; 3]> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|q| DVec2::new(u.dot(q), v.dot(q)));
                if (b - a).perp_dot(c - a) < 0.0 {
                    [a, c, b]
                } else {
                    [a, b, c]
                }
            })
            .collect();
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for q in flat.iter().flatten() {
            (lo, hi) = (lo.min(*q), hi.max(*q));
        }
        let extent = (hi - lo).max(DVec2::splat(f64::MIN_POSITIVE));
        let cells_of = |side: usize| {
            let scale = DVec2::splat(side as f64) / extent;
            move |t: &[DVec2; 3]| {
                let cell = |q: DVec2| {
                    let c = ((q - lo) * scale).floor();
                    (
                        (c.x.max(0.0) as usize).min(side - 1),
                        (c.y.max(0.0) as usize).min(side - 1),
                    )
                };
                let (a, b) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
                (cell(a), cell(b))
            }
        };
        // About two cells per triangle: a few triangles per cell whatever the mesh's size. Long
        // slivers (a fan of many triangles about a disc's centre) would each list every cell
        // of their bounds, so the grid is coarsened until the lists hold at most
        // MAX_LISTED per triangle: slower look-ups rather than unbounded memory.
        const MAX_LISTED: usize = 16;
        let mut side = ((2.0 * flat.len() as f64).sqrt().ceil() as usize).clamp(1, 1024);
        while side > 1 {
            let cells = cells_of(side);
            let listed: usize = flat
                .iter()
                .map(|t| {
                    let ((x0, y0), (x1, y1)) = cells(t);
                    (x1 - x0 + 1) * (y1 - y0 + 1)
                })
                .sum();
            if listed <= MAX_LISTED * flat.len() {
                break;
            }
            side /= 2;
        }
        let scale = DVec2::splat(side as f64) / extent;
        let cells = cells_of(side);
        let mut lists = vec![Vec::new(); side * side];
        for (k, t) in flat.iter().enumerate() {
            let ((x0, y0), (x1, y1)) = cells(t);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    lists[y * side + x].push(k as u32);
                }
            }
        }
        let mut start = Vec::with_capacity(lists.len() + 1);
        let mut members = Vec::new();
        start.push(0);
        for list in lists {
            members.extend(list);
            start.push(members.len() as u32);
        }
        Coverage {
            u,
            v,
            lo,
            scale,
            side,
            triangles: flat,
            start,
            members,
        }
    }

    fn memory_bytes(&self) -> usize {
        self.triangles.len() * std::mem::size_of::<[DVec2; 3]>()
            + (self.start.len() + self.members.len()) * std::mem::size_of::<u32>()
    }

    /// Whether the point of plane coordinates `q` lies on one of the triangles (edges
    /// included).
    fn contains(&self, q: DVec2) -> bool {
        let c = (q - self.lo) * self.scale;
        // Within a cell's rounding of the bounds: the cell tests decide.
        if !(c.x >= -1e-9 && c.y >= -1e-9)
            || c.x > self.side as f64 + 1e-9
            || c.y > self.side as f64 + 1e-9
        {
            return false;
        }
        let (x, y) = (
            (c.x as usize).min(self.side - 1),
            (c.y as usize).min(self.side - 1),
        );
        let k = y * self.side + x;
        self.members[self.start[k] as usize..self.start[k + 1] as usize]
            .iter()
            .any(|&t| {
                let [a, b, c] = self.triangles[t as usize];
                // A tolerance of the triangle's own size, so that shared edges leave no crack.
                let eps = -1e-12 * (b - a).perp_dot(c - a).abs();
                (b - a).perp_dot(q - a) >= eps
                    && (c - b).perp_dot(q - b) >= eps
                    && (a - c).perp_dot(q - c) >= eps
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

/// The plane's triangles replaced by a triangulation of their outline, when they tile a
/// region without overlaps: a ground exported as a 300,000-triangle grid becomes two triangles,
/// and Lambert's sum costs O(outline) per receiver instead of O(triangles) (such a ground took
/// 73 s for 4,000 receivers). `None` (keep the triangles) unless every check holds: the
/// triangles, welded by their exact corners and wound one way in the plane, share each inner
/// edge with exactly one neighbour the other way round; the edges that no neighbour shares
/// close into loops without a vertex where two loops touch; each hole (a loop wound the other
/// way) lies in an outer loop; and the triangulation's area equals the triangles' to 1e-9.
/// Vertices that lie on a straight run of the outline are dropped first, to 1e-12 of the
/// edges' lengths. The corners are the mesh's own, so the shape is the same polygon.
fn outline_triangulation(triangles: &[[DVec3; 3]], normal: DVec3) -> Option<Vec<[DVec3; 3]>> {
    use std::collections::HashMap;
    let (u, v) = normal.any_orthonormal_pair();
    let flat = |q: DVec3| DVec2::new(u.dot(q), v.dot(q));
    let mut corners: Vec<DVec3> = Vec::new();
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut weld = |q: DVec3| -> u32 {
        *index
            .entry(q.to_array().map(f64::to_bits))
            .or_insert_with(|| {
                corners.push(q);
                corners.len() as u32 - 1
            })
    };
    // Directed edges of the triangles wound counter-clockwise in (u, v).
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    let mut area = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(&mut weld);
        let twice = (flat(t[1]) - flat(t[0])).perp_dot(flat(t[2]) - flat(t[0]));
        if twice == 0.0 {
            return None;
        }
        area += twice.abs() / 2.0;
        let ring = if twice > 0.0 { [a, b, c] } else { [a, c, b] };
        for k in 0..3 {
            let e = (ring[k], ring[(k + 1) % 3]);
            if e.0 == e.1 {
                return None;
            }
            *edges.entry(e).or_insert(0) += 1;
        }
    }
    // The outline: edges no neighbour runs back along, one leaving each vertex.
    let mut next: HashMap<u32, u32> = HashMap::new();
    for (&(a, b), &count) in &edges {
        if count > 1 {
            return None;
        }
        if !edges.contains_key(&(b, a)) && next.insert(a, b).is_some() {
            return None;
        }
    }
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut seen = std::collections::HashSet::new();
    let mut loops: Vec<Vec<u32>> = Vec::new();
    for s in starts {
        if seen.contains(&s) {
            continue;
        }
        let mut ring = vec![s];
        seen.insert(s);
        let mut at = *next.get(&s)?;
        while at != s {
            if !seen.insert(at) || ring.len() > next.len() {
                return None;
            }
            ring.push(at);
            at = *next.get(&at)?;
        }
        // Straight runs: a vertex in line with its neighbours adds nothing to the shape.
        let p = |i: u32| flat(corners[i as usize]);
        let mut k = 0;
        while ring.len() > 3 && k < ring.len() {
            let n = ring.len();
            let (a, b, c) = (p(ring[(k + n - 1) % n]), p(ring[k]), p(ring[(k + 1) % n]));
            let (d0, d1) = (b - a, c - b);
            if d0.perp_dot(d1).abs() <= 1e-12 * d0.length() * d1.length() && d0.dot(d1) > 0.0 {
                ring.remove(k);
            } else {
                k += 1;
            }
        }
        loops.push(ring);
    }
    let signed = |ring: &[u32]| -> f64 {
        let n = ring.len();
        (0..n)
            .map(|k| {
                let (a, b) = (
                    flat(corners[ring[k] as usize]),
                    flat(corners[ring[(k + 1) % n] as usize]),
                );
                a.perp_dot(b)
            })
            .sum::<f64>()
            / 2.0
    };
    let inside = |q: DVec2, ring: &[u32]| -> bool {
        let n = ring.len();
        let mut odd = false;
        for k in 0..n {
            let (a, b) = (
                flat(corners[ring[k] as usize]),
                flat(corners[ring[(k + 1) % n] as usize]),
            );
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                odd = !odd;
            }
        }
        odd
    };
    let (outer, holes): (Vec<Vec<u32>>, Vec<Vec<u32>>) =
        loops.into_iter().partition(|ring| signed(ring) > 0.0);
    let mut holes_of: Vec<Vec<&Vec<u32>>> = vec![Vec::new(); outer.len()];
    for hole in &holes {
        // A hole belongs to the smallest outer loop around it.
        let q = flat(corners[hole[0] as usize]);
        let home = (0..outer.len())
            .filter(|&o| inside(q, &outer[o]))
            .min_by(|&a, &b| signed(&outer[a]).total_cmp(&signed(&outer[b])))?;
        holes_of[home].push(hole);
    }
    let mut out = Vec::new();
    let mut earcut = earcut::Earcut::new();
    let (mut ids, mut starts, mut tris) = (Vec::new(), Vec::new(), Vec::new());
    let mut covered = 0.0;
    for (o, ring) in outer.iter().enumerate() {
        ids.clear();
        starts.clear();
        ids.extend_from_slice(ring);
        for hole in &holes_of[o] {
            starts.push(ids.len() as u32);
            ids.extend_from_slice(hole);
        }
        earcut.earcut(
            ids.iter().map(|&i| flat(corners[i as usize]).to_array()),
            &starts,
            &mut tris,
        );
        for t in tris.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|k: u32| corners[ids[k as usize] as usize]);
            covered += (flat(b) - flat(a)).perp_dot(flat(c) - flat(a)).abs() / 2.0;
            out.push([a, b, c]);
        }
    }
    ((covered - area).abs() <= 1e-9 * area).then_some(out)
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
