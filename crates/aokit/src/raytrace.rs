//! Ray queries against a triangle soup: a BVH built by `obvhs` (PLOC with parallel reinsertion,
//! collapsed to an 8-wide CWBVH), traversed by aokit's own kernel.
//!
//! This work is based on:
//! - D. Meister & J. Bittner, "Parallel Locally-Ordered Clustering for Bounding Volume Hierarchy
//!   Construction", IEEE TVCG 2018 (the builder, in `obvhs`);
//! - H. Ylitie, T. Karras & S. Laine, "Efficient Incoherent Ray Traversal on GPUs Through
//!   Compressed Wide BVHs", HPG 2017 (the 8-wide tree, in `obvhs`);
//! - S. Woop, C. Benthin & I. Wald, "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013 (the
//!   triangle test, in the form of pbrt-v4 §6.5.3);
//! - M. Pharr, W. Jakob & G. Humphreys, "Physically Based Rendering", 4th ed., §6.8 (robust
//!   ray origins and conservative box tests).
//!
//! Why not `obvhs`'s traversal: it clamps every box entry to a fixed `t ≥ 1e-4`, so hits closer
//! than that are lost (on the bunny, 115 of 2.3 M AO rays, up to 0.69 error on a vertex), and
//! the constant does not scale with the mesh. Here the tree's 8-wide nodes are decoded once into
//! exact `f32` child boxes (tighter than the 8-bit quantized ones), and the kernel honours each
//! ray's own `t_min`. Ray origins are offset by a bound on the floating-point error of the
//! position and of the triangles it lies on ([`Bvh::offset_origin`]), not by an epsilon tuned per
//! mesh nor by the scene's extent: a stray triangle far away or a translation of the whole mesh
//! does not change the offsets of the others.
//!
//! Why a watertight triangle test (Woop et al. rather than Möller–Trumbore, used before): no ray
//! leaks between triangles that share an edge or a vertex. Möller–Trumbore evaluates a shared
//! edge from a different corner in each of its two triangles (`v0 + u·e1 + v·e2`, edges stored
//! per triangle), so the two round differently and a ray through the edge can miss both: isolated
//! black pixels on closed meshes in `render` (the bunny's ear), AO rays escaping closed objects.
//! Aimed at (or within 1e-7..1e-5 of) the shared edges and vertices of a closed icosphere, 2.2%
//! of the rays went through it (tests/it/raytrace.rs). Woop et al. translate the triangle's exact
//! corners by the ray origin and shear them into a space where the ray is the +z axis, so a corner
//! shared by two triangles becomes the same bits in both, and each edge function
//! `x_i·y_j − y_i·x_j` is exactly the negation of its neighbour's (recomputed in `f64`, exact in
//! sign, where it rounds to zero): none of those rays leaks now, and a ray exactly on an edge hits
//! at least one of its triangles. The distance along the ray is taken from the triangle's plane,
//! not from the paper's ray-space sum, which fails on triangles much larger than the distance to
//! the hit (see `plane_distance`). The slab test had its own leak, fixed with it: its fused
//! `plane·(1/d) − origin/d` erred by an ulp of `origin/d`, which for a short ray towards a vertex
//! is far more than the slack on box exits, so leaf boxes with the vertex on a face were skipped.
//!
//! Memory: meshes of more than about a million triangles are built in parts (runs of a Morton
//! curve over the triangles' centroids, each built by obvhs alone and appended under nodes of up
//! to eight runs), because obvhs's builder holds about 230 bytes per triangle while it builds;
//! a part bounds that by the part (BENCHMARKS "Scale"). Smaller meshes are built whole.
//!
//! Huge triangles: the few triangles over `HugeSet::RATIO` (4096) times the median's extent (a ground
//! of side 10⁸ under objects of size 1) are kept out of the tree and traced in f64 beside it, so
//! points on them need no offset of f32's rounding of their size (`HugeSet`).
//!
//! Robustness: triangles that coincide exactly (the same three corners) are built into the tree
//! once, since the PLOC builder's nearest-neighbour merging degrades to quadratic time on equal
//! boxes (16,000 copies of one triangle took 3.5 s, 100,000 would take minutes); occlusion is the
//! same and a closest hit returns the lowest-numbered copy. The traversal stack is fixed-size for
//! speed and spills into a heap vector on the rare trees deeper than it, so no child is ever
//! dropped.

use glam::{DVec3, Vec3};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// Marks a child slot as a leaf: bits 0..28 first triangle, bits 28..31 count.
const LEAF_BIT: u32 = 1 << 31;
const EMPTY: u32 = u32::MAX;
/// Meshes of more triangles are built in parts of about this many ([`Bvh::new`]),
/// [`PARTS_AT_ONCE`] at a time. On the 10M-triangle height field (BENCHMARKS, "Scale"), parts of
/// 2^20 one at a time built in 8.3–9.4 s at 130 B/triangle peak; 2^19 two at a time in 6.2 s at
/// 153; 2^18 two at a time in 5.8–7.1 s at 144, tracing within the noise of the others.
const PART_TRIANGLES: usize = 1 << 18;
const PARTS_AT_ONCE: usize = 2;
/// A node with every child slot empty (boxes that no ray enters).
const EMPTY_NODE: Node = Node {
    planes: [
        [f32::INFINITY; 8],
        [f32::INFINITY; 8],
        [f32::INFINITY; 8],
        [f32::NEG_INFINITY; 8],
        [f32::NEG_INFINITY; 8],
        [f32::NEG_INFINITY; 8],
    ],
    child: [EMPTY; 8],
    leaf_slots: 0,
    inner_slots: 0,
};
/// Triangles a tree can index: a leaf's first triangle has 28 bits.
pub const MAX_TRIANGLES: usize = (1 << 28) - 1;
/// Fixed traversal stack entries. A node pushes at most 7 children above the one it visits
/// next, so trees up to 36 levels deep never spill; deeper ones spill into a heap vector.
const STACK: usize = 256;

/// Whether the AVX2 kernels may run: they use FMA as well, which a few AVX2 machines (and
/// emulators) lack.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn simd() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Whether the AVX-512 packet kernel may run ([`Bvh::occluded_bundle`]): besides [`simd`]'s
/// features it needs AVX-512F, DQ (broadcasts of eight floats) and BMI2 (`pext`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("bmi2")
}

/// One 8-wide node with exact child boxes in structure-of-arrays form, so that one loop over
/// eight lanes compiles to vector code.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node {
    /// Rows 0..3: child box minima in x, y, z; rows 3..6: maxima.
    planes: [[f32; 8]; 6],
    child: [u32; 8],
    /// Bit `c`: slot `c` holds a leaf; a node (inner). Empty slots are in neither. (In the
    /// node's padding: it stays 256 bytes.)
    leaf_slots: u8,
    inner_slots: u8,
}

impl Node {
    /// Sets child slot `c` to `child` (a node index or a leaf code) with the box `lo`–`hi`.
    fn set_child(&mut self, c: usize, lo: Vec3, hi: Vec3, child: u32) {
        for a in 0..3 {
            self.planes[a][c] = lo[a];
            self.planes[a + 3][c] = hi[a];
        }
        self.child[c] = child;
        let bit = 1u8 << c;
        (self.leaf_slots, self.inner_slots) = if child == EMPTY {
            (self.leaf_slots & !bit, self.inner_slots & !bit)
        } else if child & LEAF_BIT != 0 {
            (self.leaf_slots | bit, self.inner_slots & !bit)
        } else {
            (self.leaf_slots & !bit, self.inner_slots | bit)
        };
    }

    /// Child `c`'s box.
    #[inline(always)]
    fn child_box(&self, c: usize) -> (Vec3, Vec3) {
        let p = &self.planes;
        (
            Vec3::new(p[0][c], p[1][c], p[2][c]),
            Vec3::new(p[3][c], p[4][c], p[5][c]),
        )
    }
}

/// The triangles of a leaf child slot (`child` has [`LEAF_BIT`] set): first and count packed
/// as its bits 0..28 and 28..31.
#[inline(always)]
fn leaf_range(child: u32) -> std::ops::Range<usize> {
    let first = (child & 0x0fff_ffff) as usize;
    first..first + ((child >> 28) & 7) as usize
}

/// A triangle by its exact corners, as the mesh gives them: a corner shared by two triangles has
/// the same bits in both, which the watertight test needs ([`intersect`]).
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Tri {
    v0: Vec3,
    v1: Vec3,
    v2: Vec3,
}

// The packet kernel loads a triangle's nine coordinates as two overlapping runs of eight.
const _: () = assert!(std::mem::size_of::<Tri>() == 36);

impl Tri {
    /// The corners' coordinates: `v0.x, v0.y, v0.z, v1.x, ..., v2.z`.
    #[inline(always)]
    fn coords(&self) -> &[f32; 9] {
        // SAFETY: `Tri` is `repr(C)` of three `Vec3`s, each `repr(C)` of three `f32`s, 36 bytes
        // without padding (asserted above).
        unsafe { &*(self as *const Tri as *const [f32; 9]) }
    }
}

/// The nearest intersection along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// Index into the triangle list the BVH was built from.
    pub triangle: u32,
    /// Barycentric coordinates of the hit: `p = (1-u-v)·a + u·b + v·c`.
    pub u: f32,
    pub v: f32,
}

/// A bounding volume hierarchy over triangles, for closest-hit and any-hit queries.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<Tri>,
    /// Original triangle index of each entry of `tris`.
    tri_ids: Vec<u32>,
    /// Triangles far larger than the mesh's typical one, kept out of the tree and tested in
    /// f64 ([`Huge`]).
    huge: HugeSet,
    /// The tree's frame: its triangles are stored less `centre` (zero but for meshes far from
    /// the origin, [`local_centre`]), and every query is moved into it.
    centre: Vec3,
    lo: Vec3,
    hi: Vec3,
    pub build_time: Duration,
}

#[inline(always)]
fn safe_inv(x: f32) -> f32 {
    // Keep products finite: 0·inf would give NaN in the slab test.
    if x.abs() < 1e-30 {
        1e30f32.copysign(x)
    } else {
        1.0 / x
    }
}

/// Relative slack on box exits that covers the rounding of the slab test (pbrt-v4 §6.8.2).
/// Whether triangle `corners` passes within `w` of `q`: its plane within `w` (signed distance
/// `s` along its unit normal `u`, both returned) and the foot of `q` within `w` of each edge's
/// inner side.
fn passes_within(q: DVec3, [a, b, c]: [DVec3; 3], w: f64) -> Option<(DVec3, f64)> {
    let normal = (b - a).cross(c - a);
    let len = normal.length();
    if len == 0.0 {
        return None;
    }
    let u = normal / len;
    let s = (q - a).dot(u);
    if s.abs() >= w.max(f64::MIN_POSITIVE) {
        return None;
    }
    let foot = q - u * s;
    [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(p, r)| {
            let e = r - p;
            (foot - p).dot(u.cross(e)) >= -w * e.length()
        })
        .then_some((u, s))
}

/// A receiver's origin, `off` along its normal from its surface, is moved in front of another
/// surface whose plane passes within `CONTACT_WITHIN · off` of it (its own faces lie about `off`
/// from it, those of a vertex whose normal departs from theirs by up to 60° too), to
/// `CONTACT_TO · off` ([`Bvh::contact_clearance`]).
const CONTACT_WITHIN: f32 = 0.5;
const CONTACT_TO: f32 = 2.0;

const BOX_EXIT_SLACK: f32 = 1.0 + 4.0 * f32::EPSILON;

/// Whether `p` (with `pm` = |p|∞) lies in the plane of triangle `t` within rounding: the
/// distance is taken in f64, so only the rounding of the coordinates themselves counts, each
/// axis by its share of the normal (a point interpolated on a triangle errs by a few ulp of the
/// corners' coordinates, so off an axis-aligned plane by none of the in-plane ones). A test
/// scaled by the corners' whole magnitude took a ball vertex 0.003 above a ground of side 2·10⁵
/// for a point on the ground, and offset its rays by the ground's size, through it.
fn on_plane(p: Vec3, pm: f32, t: [Vec3; 3]) -> bool {
    let [a, b, c] = t.map(|q| q.as_dvec3());
    let normal = (b - a).cross(c - a);
    let len = normal.length();
    if len == 0.0 {
        return false;
    }
    let unit = normal / len;
    let spread = a.abs().max(b.abs()).max(c.abs());
    let tol = 16.0 * f32::EPSILON as f64 * (pm as f64 + unit.abs().dot(spread));
    (p.as_dvec3() - a).dot(unit).abs() <= tol
}

impl Bvh {
    /// Builds a BVH over `triangles` (given by corner positions).
    ///
    /// # Panics
    /// With more than [`MAX_TRIANGLES`] triangles, or an index out of range; readers refuse
    /// such meshes before they get here ([`crate::mesh::Mesh::from_parts`]).
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bvh {
        Bvh::with_parts(positions, triangles, PART_TRIANGLES)
    }

    /// [`Bvh::new`], built in parts of at most `part` triangles once there are more than that.
    fn with_parts(positions: &[Vec3], triangles: &[[u32; 3]], part: usize) -> Bvh {
        let start = std::time::Instant::now();
        assert!(
            triangles.len() <= MAX_TRIANGLES,
            "{} triangles: a BVH indexes at most {MAX_TRIANGLES}",
            triangles.len()
        );
        let (lo, hi) = crate::mesh::bounds_of(positions);
        let centre = local_centre(positions, lo, hi);
        let moved: Vec<Vec3>;
        let positions = if centre == Vec3::ZERO {
            positions
        } else {
            moved = positions.iter().map(|&p| p - centre).collect();
            &moved
        };
        let (local_lo, local_hi) = (lo - centre, hi - centre);
        let mut unique = if triangles.len() <= part {
            unique_triangles(positions, triangles, |_| 0)
        } else {
            unique_triangles(
                positions,
                triangles,
                morton_of(positions, triangles, local_lo, local_hi),
            )
        };
        let huge = HugeSet::take_out(positions, triangles, &mut unique);
        let mut bvh = if unique.len() <= part {
            // In index order, as the whole mesh is given.
            unique.sort_unstable();
            Bvh::part(positions, triangles, &unique)
        } else {
            Bvh::in_parts(positions, triangles, &unique, part)
        };
        bvh.huge = huge;
        bvh.centre = centre;
        bvh.lo = lo;
        bvh.hi = hi;
        bvh.build_time = start.elapsed();
        bvh
    }

    /// The tree over the triangles `ids` (indices into `triangles`), built by obvhs.
    fn part(positions: &[Vec3], triangles: &[[u32; 3]], ids: &[u32]) -> Bvh {
        let soup: Vec<Triangle> = ids
            .iter()
            .map(|&k| {
                let [a, b, c] = triangles[k as usize].map(|i| positions[i as usize].into());
                Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                }
            })
            .collect();
        let mut bvh = Bvh {
            nodes: Vec::new(),
            tris: Vec::new(),
            tri_ids: Vec::new(),
            huge: HugeSet::default(),
            centre: Vec3::ZERO,
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            build_time: Duration::ZERO,
        };
        if soup.is_empty() {
            return bvh;
        }
        // `fast_build`: on the bunny's AO rays it traces as fast as `medium_build` (10.17 vs
        // 10.13 M rays/s per core, bundles) and as `slow_build` (10.0), and builds in 25 ms
        // instead of 30 ms (73 ms): for AO the build is a visible part of a bake. The steps of
        // obvhs's `build_cwbvh_from_tris`, except that the 8-wide conversion does not order each
        // node's children by octant (for the GPU traversal of Ylitie et al., which this kernel
        // does not do): the 10M-triangle height field built in 3.02–3.17 s instead of
        // 3.11–3.62 s (Zen 5, 2026-12-24), tracing as fast. A collapse of the binary tree by
        // largest child area instead of obvhs's cost-based one built no faster and traced the
        // bunny's and the height field's rays 10–12% slower.
        let params = BvhBuildParams::fast_build();
        let mut bvh2 = obvhs::ploc::PlocBuilder::with_capacity(soup.len()).build(
            params.ploc_search_distance,
            &soup,
            (0..soup.len() as u32).collect::<Vec<_>>(),
            params.sort_precision,
            params.search_depth_threshold,
        );
        obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(
            &mut bvh2,
            params.reinsertion_batch_ratio,
            None,
        );
        let cw = obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(
            &bvh2,
            params.max_prims_per_leaf.clamp(1, 3),
            false,
            false,
        );
        bvh.tri_ids = cw
            .primitive_indices
            .iter()
            .map(|&i| ids[i as usize])
            .collect();
        bvh.tris = cw
            .primitive_indices
            .iter()
            .map(|&i| {
                let t = &soup[i as usize];
                Tri {
                    v0: t.v0.into(),
                    v1: t.v1.into(),
                    v2: t.v2.into(),
                }
            })
            .collect();
        bvh.nodes = vec![EMPTY_NODE; cw.nodes.len()];
        bvh.decode(&cw, &soup, 0);
        bvh
    }

    /// A large mesh's tree, built in parts of at most `part` triangles: the triangles `ids`,
    /// sorted along a Morton curve of their centroids, are cut into runs, up to eight under a
    /// node, recursively, each run of at most `part` built by obvhs on its own and appended to
    /// the tree. obvhs's builder holds about 230 bytes per triangle while it builds (on a
    /// 10M-triangle mesh its peak was 2.3 GB over its input); building [`PARTS_AT_ONCE`] parts
    /// at a time bounds that by the parts, and the parts are appended as they are built, so no
    /// tree is held twice.
    fn in_parts(positions: &[Vec3], triangles: &[[u32; 3]], ids: &[u32], part: usize) -> Bvh {
        let mut bvh = Bvh {
            nodes: Vec::new(),
            tris: Vec::with_capacity(ids.len()),
            tri_ids: Vec::with_capacity(ids.len()),
            huge: HugeSet::default(),
            centre: Vec3::ZERO,
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            build_time: Duration::ZERO,
        };
        let mut leaves = Vec::new();
        plan_runs(ids, part, &mut |run| leaves.push(run));
        let mut parts = Parts {
            positions,
            triangles,
            leaves,
            next: 0,
            built: std::collections::VecDeque::new(),
        };
        bvh.append_runs(ids, part, &mut parts);
        drop(parts);
        release_freed_memory();
        bvh
    }

    /// Appends the node over the (Morton-sorted) triangles `ids`, split into up to eight runs
    /// as [`plan_runs`] splits them, and the runs' trees below it; returns its bounds.
    fn append_runs(&mut self, ids: &[u32], part: usize, parts: &mut Parts) -> (Vec3, Vec3) {
        let slot = self.nodes.len();
        self.nodes.push(EMPTY_NODE);
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for (c, run) in runs_of(ids, part).enumerate() {
            let child = self.nodes.len() as u32;
            let (run_lo, run_hi) = if run.len() <= part {
                let sub = parts.next();
                debug_assert_eq!(sub.tris.len(), run.len());
                self.append_part(sub)
            } else {
                self.append_runs(run, part, parts)
            };
            self.nodes[slot].set_child(c, run_lo, run_hi, child);
            lo = lo.min(run_lo);
            hi = hi.max(run_hi);
        }
        (lo, hi)
    }

    /// Appends a part's tree (its root first) and returns its bounds.
    fn append_part(&mut self, sub: Bvh) -> (Vec3, Vec3) {
        let (node_base, tri_base) = (self.nodes.len() as u32, self.tris.len() as u32);
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for c in (0..8).filter(|&c| sub.nodes[0].child[c] != EMPTY) {
            let (a, b) = sub.nodes[0].child_box(c);
            lo = lo.min(a);
            hi = hi.max(b);
        }
        // Offsets stay within a leaf's 28 bits of first triangle: `new` bounds the total.
        self.nodes.extend(sub.nodes.iter().map(|n| {
            let mut n = *n;
            for child in n.child.iter_mut().filter(|c| **c != EMPTY) {
                *child += if *child & LEAF_BIT != 0 {
                    tri_base
                } else {
                    node_base
                };
            }
            n
        }));
        self.tris.extend_from_slice(&sub.tris);
        self.tri_ids.extend_from_slice(&sub.tri_ids);
        (lo, hi)
    }

    /// Fills node `i` from the CWBVH and returns its exact bounds.
    fn decode(&mut self, cw: &obvhs::cwbvh::CwBvh, soup: &[Triangle], i: usize) -> (Vec3, Vec3) {
        let src = cw.nodes[i];
        let (mut node_lo, mut node_hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for c in 0..8 {
            if src.is_child_empty(c) {
                continue;
            }
            let (lo, hi, child) = if src.is_leaf(c) {
                let (first, count) = src.child_primitives(c);
                let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
                for k in first..first + count {
                    let t = &soup[cw.primitive_indices[k as usize] as usize];
                    for v in [t.v0, t.v1, t.v2] {
                        lo = lo.min(v.into());
                        hi = hi.max(v.into());
                    }
                }
                // `new` bounds the triangle count, so `first` fits its 28 bits.
                debug_assert!((1..8).contains(&count) && first < (1 << 28));
                (lo, hi, LEAF_BIT | (count << 28) | first)
            } else {
                let j = src.child_node_index(c) as usize;
                let (lo, hi) = self.decode(cw, soup, j);
                (lo, hi, j as u32)
            };
            self.nodes[i].set_child(c, lo, hi, child);
            node_lo = node_lo.min(lo);
            node_hi = node_hi.max(hi);
        }
        (node_lo, node_hi)
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len() + self.huge.tris.len()
    }

    /// Bounds of the positions the BVH was built from.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.lo, self.hi)
    }

    /// Bytes held by the tree and its triangles.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + self.tris.len() * (std::mem::size_of::<Tri>() + 4)
            + self.huge.memory_bytes()
    }

    /// A ray origin for leaving the surface at `p` with unit normal `n` (either side): `p` moved
    /// along `n` by [`Bvh::offset_distance`], never by a fixed distance, then in front of any
    /// other surface that passes through it ([`Bvh::contact_clearance`]).
    #[inline]
    pub fn offset_origin(&self, p: Vec3, n: Vec3) -> Vec3 {
        let off = self.offset_distance(p);
        let origin = p + n * off;
        origin + self.contact_clearance(origin, CONTACT_WITHIN * off, CONTACT_TO * off)
    }

    /// The distance [`Bvh::offset_origin`] moves a point: a bound on two errors, each scaled by
    /// what causes it (pbrt-v4 §6.8's approach, with margins rather than tight γ bounds):
    /// - the point's own rounding (`8 ε |p|∞`): an interpolated hit point lies off its triangle's
    ///   plane by a few ulp of its coordinates, and so does the offset origin once rounded;
    /// - the intersection test's rounding against the triangles `p` lies on (`64 ε L`, `L` their
    ///   largest edge extent, [`Bvh::local_scale`]): the watertight test's `t` is the sum of the
    ///   corners' ray-space depths weighted by their edge functions, over the determinant; each
    ///   term errs by a few ulp of the corners' coordinates relative to the origin (pbrt-v4
    ///   §6.8.7 bounds it), which for an origin on the triangle are at most its size, so `t`
    ///   errs by a few ulp of the triangle's size, as Möller–Trumbore's did (rays nearly in
    ///   the triangle's plane aside, for both).
    ///
    /// Neither depends on the scene's extent, so a stray far triangle or a translation leaves the
    /// offsets of everything else as they were.
    ///
    /// The huge triangles held apart (`HugeSet`) are tested in f64, so their share is 64 f64
    /// epsilons of their size: a point on a ground of side 10⁸ moves by about 10⁻⁶, not by the
    /// 760 units that f32's rounding of the ground's corners would ask for.
    pub fn offset_distance(&self, p: Vec3) -> f32 {
        self.offset_in_frame(p, p - self.centre)
    }

    /// The intersection tests' share of the offset at `q`, in the tree's frame.
    fn rounding_offset(&self, q: Vec3) -> f32 {
        64.0 * f32::EPSILON * self.local_scale_at(q)
            + (64.0 * f64::EPSILON * self.huge.scale_at(q)) as f32
    }

    /// [`Bvh::occluded_bundle`] for rays leaving a corner `p` of the mesh's triangles with unit
    /// normal `n` (a corner is exact in the tree's frame; a point computed in world coordinates,
    /// such as a centroid, is not, and takes [`Bvh::offset_origin`]): the origin is offset as
    /// [`Bvh::offset_origin`] does, but in the tree's frame, where a mesh far from the world's
    /// origin has coordinates of its own size. In world coordinates the offset of a vertex of a
    /// scene 10⁴ from the origin had to cover f32's rounding there (8ε · 10⁴, about 10 mm), and
    /// pushed the lowest vertices of a ball 2 mm above a ground through it.
    pub fn occluded_bundle_from_corner(
        &self,
        p: Vec3,
        n: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
        occluded: &mut [bool],
    ) {
        assert_eq!(dirs.len(), occluded.len(), "one answer per ray");
        let q = p - self.centre;
        let off = self.offset_in_frame(q, q);
        let origin = q + n * off;
        let origin =
            origin + self.clearance_in_frame(origin, CONTACT_WITHIN * off, CONTACT_TO * off);
        self.occluded_bundle_local(origin, dirs, t_min, t_max, occluded);
    }

    /// [`Bvh::offset_distance`]'s two shares for a point `q` in the tree's frame whose own
    /// rounding is that of the coordinates `rounded` (the world's for a computed point, the
    /// tree's for a mesh corner, which is exact there).
    fn offset_in_frame(&self, rounded: Vec3, q: Vec3) -> f32 {
        8.0 * f32::EPSILON * rounded.abs().max_element() + self.rounding_offset(q)
    }

    /// The largest extent of the triangles that `p` lies on (within rounding of its coordinates
    /// and theirs), 0 for a point on none: a point query down the boxes that contain `p`.
    pub fn local_scale(&self, p: Vec3) -> f32 {
        self.local_scale_at(p - self.centre)
    }

    /// [`Bvh::local_scale`] of a point in the tree's frame.
    fn local_scale_at(&self, p: Vec3) -> f32 {
        if !p.is_finite() {
            return 0.0;
        }
        let pm = p.abs().max_element();
        let mut scale = 0f32;
        self.for_each_in_tree_near(p, 0.0, |k| {
            let tri = &self.tris[k];
            let (a, b, c) = (tri.v0, tri.v1, tri.v2);
            let (e1, e2) = (b - a, c - a);
            let extent = e1.abs().max(e2.abs()).max((c - b).abs()).max_element();
            if extent <= scale {
                return;
            }
            let tol = 16.0 * f32::EPSILON * (pm.max(a.abs().max_element()) + extent);
            let in_box =
                p.cmpge(a.min(b).min(c) - tol).all() && p.cmple(a.max(b).max(c) + tol).all();
            if in_box && on_plane(p, pm, [a, b, c]) {
                scale = extent;
            }
        });
        scale
    }

    /// Calls `f` with the index into `tris` of every triangle in a leaf whose box, grown by
    /// `reach` and by rounding of the coordinates, holds `local` (the tree's frame): the point
    /// walk of [`Bvh::local_scale`] and [`Bvh::contact_clearance`].
    fn for_each_in_tree_near(&self, local: Vec3, reach: f32, mut f: impl FnMut(usize)) {
        if self.nodes.is_empty() {
            return;
        }
        let pm = local.abs().max_element();
        let mut stack = Stack::<u32, STACK>::new(0);
        while let Some(node_index) = stack.pop() {
            let node = &self.nodes[node_index as usize];
            for c in 0..8 {
                let child = node.child[c];
                if child == EMPTY {
                    continue;
                }
                let (lo, hi) = node.child_box(c);
                let slack =
                    reach + 16.0 * f32::EPSILON * pm.max(lo.abs().max(hi.abs()).max_element());
                if !(local.cmpge(lo - slack).all() && local.cmple(hi + slack).all()) {
                    continue;
                }
                if child & LEAF_BIT == 0 {
                    stack.push(child);
                    continue;
                }
                leaf_range(child).for_each(&mut f);
            }
        }
    }

    /// How far to move a receiver's ray origin clear of the surfaces that pass through it: in front of
    /// each triangle whose plane lies within `within` of `origin` and that reaches within
    /// `within` of its foot there, to `to` in front of that plane (triangles in tree order, each
    /// seeing the origin as the ones before left it, so a fan of coplanar triangles moves it
    /// once).
    ///
    /// Why: a receiver is moved off its own surface along its normal ([`Bvh::offset_origin`]),
    /// which does not move it off another part's surface where parts touch — the ground's
    /// vertex under a wall, a wall's vertex on the ground, duplicated seam vertices. There the
    /// origin lies on the other surface's plane to within rounding, and whether that surface
    /// blocks half the hemisphere or nothing depended on the sign of a rounding error (on a prop
    /// of touching parts turned by a transform, 0.5 either way). AO's value there is its limit
    /// from the open side: the surface is seen from its front, as from points beside the
    /// contact line. The reference and hemiraster both keep this convention.
    ///
    /// Returns the displacement, computed in f64, so that a caller working relative to the
    /// receiver (hemiraster's tangent space) adds it without the rounding of the world's
    /// coordinates.
    pub fn contact_clearance(&self, origin: Vec3, within: f32, to: f32) -> Vec3 {
        self.clearance_in_frame(origin - self.centre, within, to)
    }

    /// [`Bvh::contact_clearance`] of an origin in the tree's frame.
    fn clearance_in_frame(&self, local: Vec3, within: f32, to: f32) -> Vec3 {
        if within.is_nan() || within <= 0.0 || !local.is_finite() {
            return Vec3::ZERO;
        }
        let start = local.as_dvec3();
        let mut o = start;
        let (w, to) = (within as f64, to as f64);
        self.for_each_near(local, within, |_, corners| {
            if let Some((u, s)) = passes_within(o, corners, w) {
                o += u * (to - s);
            }
        });
        (o - start).as_vec3()
    }

    /// The original indices of the triangles that pass within `reach` of `p` (its plane within
    /// `reach`, and the foot of `p` on it within `reach` of the triangle), appended to `out`.
    pub fn triangles_near(&self, p: Vec3, reach: f32, out: &mut Vec<u32>) {
        if reach.is_nan() || reach < 0.0 || !p.is_finite() {
            return;
        }
        let local = p - self.centre;
        let q = local.as_dvec3();
        self.for_each_near(local, reach, |id, corners| {
            if passes_within(q, corners, reach as f64).is_some() {
                out.push(id);
            }
        });
    }

    /// Calls `f` with the original index and the corners (the tree's frame, in f64) of every
    /// triangle whose box, grown by `reach` and rounding, holds `local` (the tree's frame).
    fn for_each_near(&self, local: Vec3, reach: f32, mut f: impl FnMut(u32, [DVec3; 3])) {
        self.for_each_in_tree_near(local, reach, |k| {
            let tri = &self.tris[k];
            f(
                self.tri_ids[k],
                [tri.v0, tri.v1, tri.v2].map(|v| v.as_dvec3()),
            );
        });
        let pm = local.abs().max_element();
        let q = local.as_dvec3();
        self.huge.walk(
            &mut f,
            |_, node| {
                let slack = reach as f64 + 16.0 * f32::EPSILON as f64 * (pm as f64);
                q.cmpge(node.lo - slack).all() && q.cmple(node.hi + slack).all()
            },
            |f, h| {
                f(h.id, h.corners);
                false
            },
        );
    }

    /// True if any triangle is hit at `t_min < t < t_max` along `origin + t·dir`.
    #[inline]
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        let origin = origin - self.centre;
        if !self.huge.is_empty() && self.huge.hit::<true>(origin, dir, t_min, t_max).is_some() {
            return true;
        }
        #[cfg(target_arch = "x86_64")]
        {
            if simd() {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { self.occluded_avx2(origin, dir, t_min, t_max) };
            }
        }
        self.traverse::<true, false, STACK>(origin, dir, t_min, t_max)
            .is_some()
    }

    /// Any-hit queries for rays that share one origin (an AO receiver's bundle): `occluded[k]`
    /// is set to whether ray `origin + t·dirs[k]` hits a triangle at `t_min < t < t_max`.
    ///
    /// On AVX2 machines the rays are traced eight at a time as a packet, on AVX-512 machines
    /// bundles of more than eight sixteen at a time (`Bvh::occluded_packet_avx512`): each
    /// node is fetched once for the packet, the box offsets `plane − origin` are shared, and so
    /// are the triangles' corners relative to the origin in the watertight test (each lane
    /// permutes and shears them for its own ray). The box and triangle arithmetic is the single-ray test's, operation for
    /// operation, so the answers are those of [`Bvh::occluded`] on every machine.
    pub fn occluded_bundle(
        &self,
        origin: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
        occluded: &mut [bool],
    ) {
        assert_eq!(dirs.len(), occluded.len(), "one answer per ray");
        self.occluded_bundle_local(origin - self.centre, dirs, t_min, t_max, occluded);
    }

    /// [`Bvh::occluded_bundle`] from an origin in the tree's frame.
    fn occluded_bundle_local(
        &self,
        origin: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
        occluded: &mut [bool],
    ) {
        self.occluded_bundle_tree(origin, dirs, t_min, t_max, occluded);
        if !self.huge.is_empty() {
            for (d, out) in dirs.iter().zip(occluded.iter_mut()) {
                *out = *out || self.huge.hit::<true>(origin, *d, t_min, t_max).is_some();
            }
        }
    }

    /// [`Bvh::occluded_bundle`] against the tree alone.
    fn occluded_bundle_tree(
        &self,
        origin: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
        occluded: &mut [bool],
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            // Sixteen-ray packets only for bundles of more than eight: with eight rays (a
            // vertex of the height field's benchmark) the eight-ray kernel traced 6.0–6.2 M
            // rays/s per core against 4.9–5.1, with 64 and 256 (the bunny's) 16.5–17.3 and
            // 18.2–19.4 against 17.4–18.1 and 21.0–21.3 (Zen 5, 2026-12-24).
            if simd() {
                type Kernel = unsafe fn(&Bvh, Vec3, &[Vec3], f32, f32) -> u32;
                let (width, kernel): (usize, Kernel) = if avx512() && dirs.len() > 8 {
                    (16, Bvh::occluded_packet_avx512::<STACK>)
                } else {
                    (8, Bvh::occluded_packet_avx2::<STACK>)
                };
                for (d, out) in dirs.chunks(width).zip(occluded.chunks_mut(width)) {
                    // SAFETY: the CPU supports AVX2 and FMA, checked just above, and the
                    // sixteen-ray kernel's AVX-512F and DQ and BMI2 where it was picked.
                    let mask = unsafe { kernel(self, origin, d, t_min, t_max) };
                    for (k, o) in out.iter_mut().enumerate() {
                        *o = mask & (1 << k) != 0;
                    }
                }
                return;
            }
        }
        for (d, out) in dirs.iter().zip(occluded.iter_mut()) {
            *out = self
                .traverse::<true, false, STACK>(origin, *d, t_min, t_max)
                .is_some();
        }
    }

    /// Up to eight rays from one origin through the tree together; returns the occluded lanes.
    ///
    /// The node test holds one ray against all eight child boxes in a register (the node's
    /// plane rows translated by the origin once per node), and only the rays still active in
    /// the node test theirs; then the node's inner children are pushed and its leaves tested,
    /// each by the node's slot masks. One child against all eight rays per register, as this
    /// kernel did before, traced 11.6–12.9 M rays/s on the bunny against 12.2–16.0 this way
    /// (one core of a Zen 5 running this kernel, alternating binaries on a noisy machine,
    /// 2026-12-24), and on the 2M height field 3.4–4.0 against 4.5–4.9; the slot masks then
    /// took the bunny from 16.6 to 17.4 and the height field from 5.5 to 6.1 (quiet machine).
    /// The answers are the same.
    ///
    /// One function on purpose: cut into `#[target_feature]` helpers for the node test and the
    /// triangle test (each `#[inline]`), the same traversal traced 12% fewer rays per second on
    /// the bunny (`aokit bench trace --bundle`, 64 rays per vertex, three alternating runs of each
    /// binary on 2 cores, 2026-12-22), so the hot loop stays in one body.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn occluded_packet_avx2<const N: usize>(
        &self,
        o: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
    ) -> u32 {
        use std::arch::x86_64::*;
        let n = dirs.len().min(8);
        if self.nodes.is_empty() || n == 0 || t_max.is_nan() || t_min.is_nan() || t_max <= t_min {
            return 0;
        }
        let lanes = PacketLanes::<8>::new(o, dirs);
        // Where each lane finds its corners' permuted coordinates among the translated ones:
        // corner 0's kx, ky, kz in the first run of eight (`lo` below), corner 1's at 3 + k,
        // corner 2's in the second run (`hi`, which starts one coordinate later) at 5 + k.
        let pick: [__m256i; 9] = std::array::from_fn(|i| {
            let at = [0, 3, 5][i / 3];
            _mm256_loadu_si256(lanes.k[i % 3].map(|k| at + k).as_ptr() as *const __m256i)
        });
        let ld = |v: &[f32; 8]| _mm256_loadu_ps(v.as_ptr());
        let (sx, sy) = (ld(&lanes.s[0]), ld(&lanes.s[1]));
        let [dx, dy, dz] = lanes.d.each_ref().map(ld);
        // The origin under each of the nine coordinates' two runs of eight.
        let o_lo = _mm256_setr_ps(o.x, o.y, o.z, o.x, o.y, o.z, o.x, o.y);
        let o_hi = _mm256_setr_ps(o.y, o.z, o.x, o.y, o.z, o.x, o.y, o.z);
        let sign_bit = _mm256_set1_ps(-0.0);
        // Ray r's reciprocals in all eight lanes, to meet a node's eight children.
        let inv: [[__m256; 3]; 8] =
            std::array::from_fn(|r| lanes.inv.map(|v| _mm256_set1_ps(v[r])));
        let origin = [
            _mm256_set1_ps(o.x),
            _mm256_set1_ps(o.y),
            _mm256_set1_ps(o.z),
        ];
        let t_min_v = _mm256_set1_ps(t_min);
        let t_max_v = _mm256_set1_ps(t_max);
        let slack = _mm256_set1_ps(BOX_EXIT_SLACK);
        let zero = _mm256_setzero_ps();
        let valid: u32 = (1u32 << n) - 1;
        let mut active = valid;
        let mut stack = Stack::<(u32, u32), N>::new((0, active));
        while let Some((node_index, mask)) = stack.pop() {
            let mask = mask & active;
            if mask == 0 {
                continue;
            }
            let node = &self.nodes[node_index as usize];
            let p = &node.planes;
            let rel: [__m256; 6] = std::array::from_fn(|a| {
                _mm256_sub_ps(_mm256_load_ps(p[a].as_ptr()), origin[a % 3])
            });
            // Bit 8·r + c: ray r enters child c.
            let mut entered = 0u64;
            let mut rays = mask;
            while rays != 0 {
                let r = rays.trailing_zeros() as usize;
                rays &= rays - 1;
                let [ix, iy, iz] = inv[r];
                let (ax, bx) = (_mm256_mul_ps(rel[0], ix), _mm256_mul_ps(rel[3], ix));
                let (ay, by) = (_mm256_mul_ps(rel[1], iy), _mm256_mul_ps(rel[4], iy));
                let (az, bz) = (_mm256_mul_ps(rel[2], iz), _mm256_mul_ps(rel[5], iz));
                let near = _mm256_max_ps(
                    _mm256_max_ps(_mm256_min_ps(ax, bx), _mm256_min_ps(ay, by)),
                    _mm256_max_ps(_mm256_min_ps(az, bz), t_min_v),
                );
                let far = _mm256_min_ps(
                    _mm256_mul_ps(
                        _mm256_min_ps(
                            _mm256_max_ps(ax, bx),
                            _mm256_min_ps(_mm256_max_ps(ay, by), _mm256_max_ps(az, bz)),
                        ),
                        slack,
                    ),
                    t_max_v,
                );
                entered |=
                    (_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(near, far)) as u64) << (8 * r);
            }
            let any = children_entered(entered);
            // Byte c, bit r: ray r enters child c. A transpose, not `pext` per child: this
            // kernel also runs on Zen 1 and 2, where `pext` is microcoded and slow.
            let by_child = transpose_bits_8x8(entered);
            let lanes_into = |c: u32| (by_child >> (8 * c)) as u32 & 0xff;
            // As in the AVX-512 kernel: inner children, then leaves, by the node's slot masks.
            let mut inner = any & node.inner_slots as u32;
            while inner != 0 {
                let c = inner.trailing_zeros();
                inner &= inner - 1;
                stack.push((node.child[c as usize], lanes_into(c)));
            }
            let mut leaves = any & node.leaf_slots as u32;
            while leaves != 0 {
                let c = leaves.trailing_zeros();
                leaves &= leaves - 1;
                let (child, hit) = (node.child[c as usize], lanes_into(c));
                for tri in &self.tris[leaf_range(child)] {
                    // `intersect`, lane by lane: the corners translated by the shared origin
                    // (the nine coordinates as two overlapping runs of eight), then each lane's
                    // permutation picked out of them.
                    let c = tri.coords().as_ptr();
                    let lo = _mm256_sub_ps(_mm256_loadu_ps(c), o_lo);
                    let hi = _mm256_sub_ps(_mm256_loadu_ps(c.add(1)), o_hi);
                    let z0 = _mm256_permutevar8x32_ps(lo, pick[2]);
                    let z1 = _mm256_permutevar8x32_ps(lo, pick[5]);
                    let z2 = _mm256_permutevar8x32_ps(hi, pick[8]);
                    let shear = |k: __m256i, z: __m256, s: __m256| {
                        _mm256_add_ps(_mm256_permutevar8x32_ps(lo, k), _mm256_mul_ps(s, z))
                    };
                    let x0 = shear(pick[0], z0, sx);
                    let y0 = shear(pick[1], z0, sy);
                    let x1 = shear(pick[3], z1, sx);
                    let y1 = shear(pick[4], z1, sy);
                    let x2 =
                        _mm256_add_ps(_mm256_permutevar8x32_ps(hi, pick[6]), _mm256_mul_ps(sx, z2));
                    let y2 =
                        _mm256_add_ps(_mm256_permutevar8x32_ps(hi, pick[7]), _mm256_mul_ps(sy, z2));
                    let edge = |xi: __m256, yj: __m256, yi: __m256, xj: __m256| {
                        _mm256_sub_ps(_mm256_mul_ps(xi, yj), _mm256_mul_ps(yi, xj))
                    };
                    let mut e0 = edge(x1, y2, y1, x2);
                    let mut e1 = edge(x2, y0, y2, x0);
                    let mut e2 = edge(x0, y1, y0, x1);
                    let zeros = _mm256_or_ps(
                        _mm256_or_ps(
                            _mm256_cmp_ps::<_CMP_EQ_OQ>(e0, zero),
                            _mm256_cmp_ps::<_CMP_EQ_OQ>(e1, zero),
                        ),
                        _mm256_cmp_ps::<_CMP_EQ_OQ>(e2, zero),
                    );
                    let exact = _mm256_movemask_ps(zeros) as u32 & hit;
                    if exact != 0 {
                        // SAFETY: a register of eight `f32`s is eight `f32`s.
                        [e0, e1, e2] =
                            std::mem::transmute::<[[f32; 8]; 3], [__m256; 3]>(edges_f64_in_lanes(
                                exact,
                                std::mem::transmute::<[__m256; 3], [[f32; 8]; 3]>([x0, x1, x2]),
                                std::mem::transmute::<[__m256; 3], [[f32; 8]; 3]>([y0, y1, y2]),
                                std::mem::transmute::<[__m256; 3], [[f32; 8]; 3]>([e0, e1, e2]),
                            ));
                    }
                    let mixed = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_min_ps(_mm256_min_ps(e0, e1), e2), zero),
                        _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_max_ps(_mm256_max_ps(e0, e1), e2), zero),
                    );
                    // Most triangles a packet reaches are missed by all its rays: skip the
                    // distances then.
                    let det = _mm256_add_ps(_mm256_add_ps(e0, e1), e2);
                    let inside = _mm256_andnot_ps(mixed, _mm256_cmp_ps::<_CMP_NEQ_OQ>(det, zero));
                    let inside = _mm256_movemask_ps(inside) as u32 & hit;
                    if inside == 0 {
                        continue;
                    }
                    let (num, n) = plane_distance(tri, o);
                    let den = _mm256_add_ps(
                        _mm256_add_ps(
                            _mm256_mul_ps(dx, _mm256_set1_ps(n.x)),
                            _mm256_mul_ps(dy, _mm256_set1_ps(n.y)),
                        ),
                        _mm256_mul_ps(dz, _mm256_set1_ps(n.z)),
                    );
                    let sign = _mm256_and_ps(den, sign_bit);
                    let ts = _mm256_xor_ps(_mm256_set1_ps(num), sign);
                    let dt = _mm256_xor_ps(den, sign);
                    let in_range = _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GT_OQ>(ts, _mm256_mul_ps(t_min_v, dt)),
                        _mm256_cmp_ps::<_CMP_LT_OQ>(ts, _mm256_mul_ps(t_max_v, dt)),
                    );
                    let lanes = _mm256_movemask_ps(in_range) as u32 & inside;
                    if lanes != 0 {
                        active &= !lanes;
                        if active == 0 {
                            return valid;
                        }
                    }
                }
            }
        }
        valid & !active
    }

    /// [`Bvh::occluded_packet_avx2`] for up to sixteen rays in AVX-512 registers; returns the
    /// occluded lanes. The node test puts two rays in a register against all eight child boxes
    /// (the node's plane rows broadcast into both halves with one load each, translated by the
    /// origin once per node rather than once per child), so a node costs eight box tests for
    /// sixteen rays, and pairs of rays that are both inactive skip theirs; the triangle test has
    /// all sixteen in one register. On the bunny's AO rays this traced 18.1 M rays/s per core
    /// against 14.1 for the eight-ray kernel of the time, one child per test (Zen 5, `aokit
    /// bench trace --bundle`, 64 rays per vertex, 2026-12-24); sixteen rays with one child per
    /// test traced 16.0, eight rays in pairs 15.9. The arithmetic per ray, box and triangle is the single-ray test's, so the
    /// answers are [`Bvh::occluded`]'s.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq,avx2,fma,bmi2")]
    unsafe fn occluded_packet_avx512<const N: usize>(
        &self,
        o: Vec3,
        dirs: &[Vec3],
        t_min: f32,
        t_max: f32,
    ) -> u32 {
        use std::arch::x86_64::*;
        let n = dirs.len().min(16);
        if self.nodes.is_empty() || n == 0 || t_max.is_nan() || t_min.is_nan() || t_max <= t_min {
            return 0;
        }
        let lanes = PacketLanes::<16>::new(o, dirs);
        // Pair g: ray 2g's reciprocals in the low eight lanes, ray 2g + 1's in the high eight,
        // to meet the node's eight children broadcast into both halves.
        let inv: [[__m512; 3]; 8] = std::array::from_fn(|g| {
            lanes.inv.map(|v| {
                _mm512_insertf32x8::<1>(_mm512_set1_ps(v[2 * g]), _mm256_set1_ps(v[2 * g + 1]))
            })
        });
        // Where each lane finds its corner i's permuted coordinates among the nine translated
        // ones, which one register holds.
        let pick: [__m512i; 9] = std::array::from_fn(|i| {
            let at = 3 * (i / 3) as i32;
            _mm512_loadu_si512(lanes.k[i % 3].map(|k| at + k).as_ptr() as *const __m512i)
        });
        let ld = |v: &[f32; 16]| _mm512_loadu_ps(v.as_ptr());
        let (sx, sy) = (ld(&lanes.s[0]), ld(&lanes.s[1]));
        let [dx, dy, dz] = lanes.d.each_ref().map(ld);
        let o_all = _mm512_setr_ps(
            o.x, o.y, o.z, o.x, o.y, o.z, o.x, o.y, o.z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        );
        let origin = [
            _mm512_set1_ps(o.x),
            _mm512_set1_ps(o.y),
            _mm512_set1_ps(o.z),
        ];
        let sign_bit = _mm512_set1_ps(-0.0);
        let t_min_v = _mm512_set1_ps(t_min);
        let t_max_v = _mm512_set1_ps(t_max);
        let slack = _mm512_set1_ps(BOX_EXIT_SLACK);
        let zero = _mm512_setzero_ps();
        let valid: u32 = if n == 16 { 0xffff } else { (1u32 << n) - 1 };
        let mut active = valid;
        let mut stack = Stack::<(u32, u32), N>::new((0, active));
        while let Some((node_index, mask)) = stack.pop() {
            let mask = mask & active;
            if mask == 0 {
                continue;
            }
            let node = &self.nodes[node_index as usize];
            let p = &node.planes;
            let rel: [__m512; 6] = std::array::from_fn(|a| {
                _mm512_sub_ps(
                    _mm512_broadcast_f32x8(_mm256_load_ps(p[a].as_ptr())),
                    origin[a % 3],
                )
            });
            let mut entered = [0u64; 2];
            for (g, [ix, iy, iz]) in inv.iter().enumerate() {
                if mask >> (2 * g) & 3 == 0 {
                    continue;
                }
                let (ax, bx) = (_mm512_mul_ps(rel[0], *ix), _mm512_mul_ps(rel[3], *ix));
                let (ay, by) = (_mm512_mul_ps(rel[1], *iy), _mm512_mul_ps(rel[4], *iy));
                let (az, bz) = (_mm512_mul_ps(rel[2], *iz), _mm512_mul_ps(rel[5], *iz));
                let near = _mm512_max_ps(
                    _mm512_max_ps(_mm512_min_ps(ax, bx), _mm512_min_ps(ay, by)),
                    _mm512_max_ps(_mm512_min_ps(az, bz), t_min_v),
                );
                let far = _mm512_min_ps(
                    _mm512_mul_ps(
                        _mm512_min_ps(
                            _mm512_max_ps(ax, bx),
                            _mm512_min_ps(_mm512_max_ps(ay, by), _mm512_max_ps(az, bz)),
                        ),
                        slack,
                    ),
                    t_max_v,
                );
                entered[g / 4] |=
                    (_mm512_cmp_ps_mask::<_CMP_LE_OQ>(near, far) as u64) << (16 * (g % 4));
            }
            let any = children_entered(entered[0] | entered[1]);
            // The lanes of `mask` that enter slot `c`.
            let lanes_into = |c: u32| {
                let col = 0x0101_0101_0101_0101 << c;
                (_pext_u64(entered[0], col) | _pext_u64(entered[1], col) << 8) as u32 & mask
            };
            // Inner children first, then leaves, each by the node's own slot masks: no branch
            // on a slot's kind (empty slots, whose inverted boxes the per-lane min/max above
            // still reports as entered, are in neither mask). On the bunny's rays this traced
            // 4% more rays per second than one loop over the slots asking each its kind, on
            // the 2M height field 10% (Zen 5, 2026-12-24).
            let mut inner = any & node.inner_slots as u32;
            while inner != 0 {
                let c = inner.trailing_zeros();
                inner &= inner - 1;
                let hit = lanes_into(c);
                if hit != 0 {
                    stack.push((node.child[c as usize], hit));
                }
            }
            let mut leaves = any & node.leaf_slots as u32;
            while leaves != 0 {
                let c = leaves.trailing_zeros();
                leaves &= leaves - 1;
                let hit = lanes_into(c);
                if hit == 0 {
                    continue;
                }
                let child = node.child[c as usize];
                let mut found = 0u32;
                for tri in &self.tris[leaf_range(child)] {
                    let c = tri.coords().as_ptr();
                    let all = _mm512_sub_ps(_mm512_maskz_loadu_ps(0x1ff, c), o_all);
                    let at = |i: usize| _mm512_permutexvar_ps(pick[i], all);
                    let (z0, z1, z2) = (at(2), at(5), at(8));
                    let x0 = _mm512_add_ps(at(0), _mm512_mul_ps(sx, z0));
                    let y0 = _mm512_add_ps(at(1), _mm512_mul_ps(sy, z0));
                    let x1 = _mm512_add_ps(at(3), _mm512_mul_ps(sx, z1));
                    let y1 = _mm512_add_ps(at(4), _mm512_mul_ps(sy, z1));
                    let x2 = _mm512_add_ps(at(6), _mm512_mul_ps(sx, z2));
                    let y2 = _mm512_add_ps(at(7), _mm512_mul_ps(sy, z2));
                    let edge = |xi: __m512, yj: __m512, yi: __m512, xj: __m512| {
                        _mm512_sub_ps(_mm512_mul_ps(xi, yj), _mm512_mul_ps(yi, xj))
                    };
                    let mut e0 = edge(x1, y2, y1, x2);
                    let mut e1 = edge(x2, y0, y2, x0);
                    let mut e2 = edge(x0, y1, y0, x1);
                    let zeros = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(e0, zero)
                        | _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(e1, zero)
                        | _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(e2, zero);
                    let exact = zeros as u32 & hit;
                    if exact != 0 {
                        // SAFETY: a register of sixteen `f32`s is sixteen `f32`s.
                        [e0, e1, e2] =
                            std::mem::transmute::<[[f32; 16]; 3], [__m512; 3]>(edges_f64_in_lanes(
                                exact,
                                std::mem::transmute::<[__m512; 3], [[f32; 16]; 3]>([x0, x1, x2]),
                                std::mem::transmute::<[__m512; 3], [[f32; 16]; 3]>([y0, y1, y2]),
                                std::mem::transmute::<[__m512; 3], [[f32; 16]; 3]>([e0, e1, e2]),
                            ));
                    }
                    let mixed = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(
                        _mm512_min_ps(_mm512_min_ps(e0, e1), e2),
                        zero,
                    ) & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(
                        _mm512_max_ps(_mm512_max_ps(e0, e1), e2),
                        zero,
                    );
                    let det = _mm512_add_ps(_mm512_add_ps(e0, e1), e2);
                    let inside =
                        (!mixed & _mm512_cmp_ps_mask::<_CMP_NEQ_OQ>(det, zero)) as u32 & hit;
                    if inside == 0 {
                        continue;
                    }
                    let (num, nrm) = plane_distance(tri, o);
                    let den = _mm512_add_ps(
                        _mm512_add_ps(
                            _mm512_mul_ps(dx, _mm512_set1_ps(nrm.x)),
                            _mm512_mul_ps(dy, _mm512_set1_ps(nrm.y)),
                        ),
                        _mm512_mul_ps(dz, _mm512_set1_ps(nrm.z)),
                    );
                    let sign = _mm512_castsi512_ps(_mm512_and_si512(
                        _mm512_castps_si512(den),
                        _mm512_castps_si512(sign_bit),
                    ));
                    let xor = |a: __m512, b: __m512| {
                        _mm512_castsi512_ps(_mm512_xor_si512(
                            _mm512_castps_si512(a),
                            _mm512_castps_si512(b),
                        ))
                    };
                    let ts = xor(_mm512_set1_ps(num), sign);
                    let dt = xor(den, sign);
                    let in_range = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(ts, _mm512_mul_ps(t_min_v, dt))
                        & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(ts, _mm512_mul_ps(t_max_v, dt));
                    found |= in_range as u32 & inside;
                    if found == hit {
                        break;
                    }
                }
                if found != 0 {
                    active &= !found;
                    if active == 0 {
                        return valid;
                    }
                }
            }
        }
        valid & !active
    }

    /// The nearest hit at `t_min < t < t_max`, if any.
    #[inline]
    pub fn closest_hit(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        let origin = origin - self.centre;
        let tree = self.closest_hit_tree(origin, dir, t_min, t_max);
        if self.huge.is_empty() {
            return tree;
        }
        // A huge triangle nearer than the tree's hit (strictly: a tie keeps the tree's).
        let bound = tree.map_or(t_max, |h| h.t);
        self.huge.hit::<false>(origin, dir, t_min, bound).or(tree)
    }

    /// [`Bvh::closest_hit`] against the tree alone.
    fn closest_hit_tree(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        #[cfg(target_arch = "x86_64")]
        {
            if simd() {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { self.closest_avx2(origin, dir, t_min, t_max) };
            }
        }
        self.traverse::<false, false, STACK>(origin, dir, t_min, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn occluded_avx2(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        self.traverse::<true, true, STACK>(origin, dir, t_min, t_max)
            .is_some()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn closest_avx2(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        self.traverse::<false, true, STACK>(origin, dir, t_min, t_max)
    }

    /// The traversal kernel. `ANY`: stop at the first hit (the triangle id is then arbitrary).
    /// `AVX`: test the eight child boxes with AVX2 intrinsics (only called where the CPU has them).
    /// `N`: fixed stack entries before spilling to the heap.
    #[inline(always)]
    fn traverse<const ANY: bool, const AVX: bool, const N: usize>(
        &self,
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<Hit> {
        // A ray from a point that is not finite, or along a NaN direction, hits nothing (the
        // AVX2 node test enters no box for it; the portable one, whose `f32::max` drops NaN,
        // entered every slot and read an empty one as a leaf).
        if self.nodes.is_empty()
            || t_max.is_nan()
            || t_min.is_nan()
            || t_max <= t_min
            || !o.is_finite()
            || d.is_nan()
        {
            return None;
        }
        let ray = SlabRay::new(o, d);
        let sheared = ShearRay::new(o, d);
        let mut best = Hit {
            t: t_max,
            triangle: u32::MAX,
            u: 0.0,
            v: 0.0,
        };
        let mut stack = Stack::<u32, N>::new(0);
        while let Some(node_index) = stack.pop() {
            let node = &self.nodes[node_index as usize];
            let mut tnear = [0f32; 8];
            let mut mask = if AVX {
                #[cfg(target_arch = "x86_64")]
                {
                    // SAFETY: AVX is only true in the AVX2 entry points.
                    unsafe { node_hits_avx2(node, &ray, t_min, best.t, &mut tnear) }
                }
                #[cfg(not(target_arch = "x86_64"))]
                unreachable!()
            } else {
                node_hits(node, &ray, t_min, best.t, &mut tnear)
            };
            // Visit leaves now; push inner children (nearest popped first for closest hits).
            let mut inner = [(0f32, 0u32); 8];
            let mut n_inner = 0;
            while mask != 0 {
                let c = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let child = node.child[c];
                if child & LEAF_BIT != 0 {
                    for k in leaf_range(child) {
                        if let Some((t, u, v)) = intersect(&self.tris[k], &sheared, t_min, best.t) {
                            best = Hit {
                                t,
                                triangle: self.tri_ids[k],
                                u,
                                v,
                            };
                            if ANY {
                                return Some(best);
                            }
                        }
                    }
                } else if ANY {
                    stack.push(child);
                } else {
                    let mut j = n_inner;
                    while j > 0 && inner[j - 1].0 < tnear[c] {
                        inner[j] = inner[j - 1];
                        j -= 1;
                    }
                    inner[j] = (tnear[c], child);
                    n_inner += 1;
                }
            }
            for &(tn, child) in &inner[..n_inner] {
                if tn <= best.t {
                    stack.push(child);
                }
            }
        }
        (best.triangle != u32::MAX).then_some(best)
    }

    /// Checks the tree's invariants: every triangle in exactly one leaf, every child box inside
    /// its parent's, every triangle inside its leaf box. Panics with a description otherwise.
    pub fn validate(&self) {
        if self.tris.is_empty() {
            assert!(self.nodes.is_empty());
            return;
        }
        let mut seen = vec![0u32; self.tris.len()];
        let mut visited_nodes = 0;
        self.validate_node(
            0,
            Vec3::NEG_INFINITY,
            Vec3::INFINITY,
            &mut seen,
            &mut visited_nodes,
        );
        assert_eq!(visited_nodes, self.nodes.len(), "unreachable nodes");
        assert!(
            seen.iter().all(|&s| s == 1),
            "a triangle is in no leaf or in several"
        );
        let mut ids = self.tri_ids.clone();
        ids.extend(self.huge.tris.iter().map(|h| h.id));
        ids.sort_unstable();
        assert!(
            ids.windows(2).all(|w| w[0] < w[1]),
            "a triangle id appears twice"
        );
    }

    fn validate_node(&self, i: usize, plo: Vec3, phi: Vec3, seen: &mut [u32], visited: &mut usize) {
        *visited += 1;
        let node = &self.nodes[i];
        for c in 0..8 {
            let child = node.child[c];
            let (leaf, inner) = (
                node.leaf_slots >> c & 1 == 1,
                node.inner_slots >> c & 1 == 1,
            );
            assert_eq!(
                (leaf, inner),
                (
                    child != EMPTY && child & LEAF_BIT != 0,
                    child != EMPTY && child & LEAF_BIT == 0
                ),
                "slot masks of node {i} disagree with slot {c}"
            );
            if child == EMPTY {
                continue;
            }
            let (lo, hi) = node.child_box(c);
            assert!(lo.cmple(hi).all(), "inverted box in node {i}");
            assert!(
                lo.cmpge(plo).all() && hi.cmple(phi).all(),
                "child box outside its parent in node {i}"
            );
            if child & LEAF_BIT != 0 {
                let range = leaf_range(child);
                assert!(!range.is_empty());
                for (s, t) in seen[range.clone()].iter_mut().zip(&self.tris[range]) {
                    *s += 1;
                    // The corners are stored exactly, and the box was taken over them.
                    for v in [t.v0, t.v1, t.v2] {
                        assert!(
                            v.cmpge(lo).all() && v.cmple(hi).all(),
                            "triangle outside its leaf box"
                        );
                    }
                }
            } else {
                self.validate_node(child as usize, lo, hi, seen, visited);
            }
        }
    }
}

/// A ray prepared for slab tests: origin, reciprocal direction, and per axis the plane row (of
/// [`Node::planes`]) met first.
///
/// A plane's distance is `(plane − origin) · (1/direction)`, as pbrt-v4 §6.8.2 has it: each step
/// errs by half an ulp of its result, so [`BOX_EXIT_SLACK`] covers it. The fused
/// `plane · (1/d) + (−origin/d)` used before erred by an ulp of `origin/d`, unbounded against the
/// distance itself: rays aimed at a vertex from close by (`|o/d| ≫ t`) lost the boxes the vertex
/// lies on the face of, and went through closed meshes.
struct SlabRay {
    o: [f32; 3],
    inv: [f32; 3],
    near: [usize; 3],
    far: [usize; 3],
}

impl SlabRay {
    #[inline(always)]
    fn new(o: Vec3, d: Vec3) -> SlabRay {
        let inv = [safe_inv(d.x), safe_inv(d.y), safe_inv(d.z)];
        // The sign of the reciprocal, not of the direction: -0.0 has a negative reciprocal.
        let near = [0, 1, 2].map(|a| if inv[a] >= 0.0 { a } else { a + 3 });
        let far = near.map(|n| if n < 3 { n + 3 } else { n - 3 });
        SlabRay {
            o: o.to_array(),
            inv,
            near,
            far,
        }
    }
}

/// Which of the node's eight children the ray enters within `[t_min, t_max]`, as a bit mask,
/// with each child's entry distance in `tnear`.
#[inline(always)]
fn node_hits(node: &Node, r: &SlabRay, t_min: f32, t_max: f32, tnear: &mut [f32; 8]) -> u32 {
    let mut t0 = [t_min; 8];
    let mut t1 = [t_max; 8];
    for a in 0..3 {
        let (np, fp) = (&node.planes[r.near[a]], &node.planes[r.far[a]]);
        for c in 0..8 {
            t0[c] = t0[c].max((np[c] - r.o[a]) * r.inv[a]);
            t1[c] = t1[c].min((fp[c] - r.o[a]) * r.inv[a] * BOX_EXIT_SLACK);
        }
    }
    let mut mask = 0u32;
    for c in 0..8 {
        mask |= ((t0[c] <= t1[c]) as u32) << c;
    }
    *tnear = t0;
    mask
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn node_hits_avx2(
    node: &Node,
    r: &SlabRay,
    t_min: f32,
    t_max: f32,
    tnear: &mut [f32; 8],
) -> u32 {
    use std::arch::x86_64::*;
    let mut t0 = _mm256_set1_ps(t_min);
    let mut t1 = _mm256_set1_ps(t_max);
    for a in 0..3 {
        let ia = _mm256_set1_ps(r.inv[a]);
        let oa = _mm256_set1_ps(r.o[a]);
        let np = _mm256_load_ps(node.planes[r.near[a]].as_ptr());
        let fp = _mm256_load_ps(node.planes[r.far[a]].as_ptr());
        t0 = _mm256_max_ps(t0, _mm256_mul_ps(_mm256_sub_ps(np, oa), ia));
        t1 = _mm256_min_ps(
            t1,
            _mm256_mul_ps(
                _mm256_mul_ps(_mm256_sub_ps(fp, oa), ia),
                _mm256_set1_ps(BOX_EXIT_SLACK),
            ),
        );
    }
    _mm256_storeu_ps(tnear.as_mut_ptr(), t0);
    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32
}

/// A ray prepared for the watertight test (Woop et al. 2013, §3): the axis along which the
/// direction is largest becomes z (`kz`), the other two follow it cyclically (`kx`, `ky`), and the
/// shear `(−d_kx/d_kz, −d_ky/d_kz)` in x and y maps the ray onto the z axis. (The paper's
/// `1/d_kz` scale of z serves its distance, which [`intersect`] takes from the plane instead.)
///
/// The paper swaps `kx` and `ky` when `d_kz < 0` to keep the triangles' winding; that flips the
/// sign of all three edge functions, of their sum and of the scaled distance, each exactly
/// (negation commutes with rounding), so for a two-sided test it changes nothing and is left out.
#[derive(Clone, Copy, Debug)]
struct ShearRay {
    /// `kx, ky, kz`, each below 3.
    k: [usize; 3],
    /// The origin's coordinates `o_kx, o_ky, o_kz`.
    o: [f32; 3],
    /// `−d_kx/d_kz, −d_ky/d_kz`.
    s: [f32; 2],
    /// The ray itself, for the distance to a triangle's plane.
    origin: Vec3,
    dir: Vec3,
}

/// The axis of the largest of `a`'s (non-negative) components, the first of equals: the ray's
/// z in ray space.
#[inline(always)]
fn dominant_axis(a: Vec3) -> usize {
    if a.x >= a.y {
        if a.x >= a.z {
            0
        } else {
            2
        }
    } else if a.y >= a.z {
        1
    } else {
        2
    }
}

impl ShearRay {
    #[inline(always)]
    fn new(o: Vec3, d: Vec3) -> ShearRay {
        let kz = dominant_axis(d.abs());
        let k = [(kz + 1) % 3, (kz + 2) % 3, kz];
        let (origin, dir) = (o, d);
        let (o, d) = (o.to_array(), d.to_array());
        let dz = d[kz];
        ShearRay {
            k,
            o: k.map(|i| o[i]),
            s: [-d[k[0]] / dz, -d[k[1]] / dz],
            origin,
            dir,
        }
    }
}

/// The edge functions `x1·y2 − y1·x2, x2·y0 − y2·x0, x0·y1 − y0·x1` of three sheared corners in
/// `f64`, where the products of `f32`s are exact and the difference is rounded once, so each
/// has its exact sign (Woop et al. §3.3): for rays through an edge or a vertex, where the `f32`
/// value rounds to 0.
#[cold]
#[inline(never)]
fn edges_f64(x: [f32; 3], y: [f32; 3]) -> [f32; 3] {
    let e = |i: usize, j: usize| (x[i] as f64 * y[j] as f64 - y[i] as f64 * x[j] as f64) as f32;
    [e(1, 2), e(2, 0), e(0, 1)]
}

/// [`edges_f64`] for the `lanes` of a packet (bit `k` for lane `k`) of `W` lanes, the other
/// lanes' edge functions `e` kept; the packet kernels pass their registers as arrays.
#[cold]
#[inline(never)]
fn edges_f64_in_lanes<const W: usize>(
    lanes: u32,
    x: [[f32; W]; 3],
    y: [[f32; W]; 3],
    mut e: [[f32; W]; 3],
) -> [[f32; W]; 3] {
    for k in 0..W {
        if lanes & (1 << k) != 0 {
            let exact = edges_f64(x.map(|v| v[k]), y.map(|v| v[k]));
            for i in 0..3 {
                e[i][k] = exact[i];
            }
        }
    }
    e
}

/// A packet's rays, lane by lane, for the packet kernels ([`Bvh::occluded_bundle`]); lanes
/// past the packet's rays repeat its last ray (and stay inactive).
struct PacketLanes<const W: usize> {
    /// `1/dx, 1/dy, 1/dz`, for the box tests.
    inv: [[f32; W]; 3],
    /// The directions.
    d: [[f32; W]; 3],
    /// The shear ([`ShearRay::s`]) in x and y.
    s: [[f32; W]; 2],
    /// The permutation [`ShearRay::k`].
    k: [[i32; W]; 3],
}

impl<const W: usize> PacketLanes<W> {
    #[inline(always)]
    fn new(o: Vec3, dirs: &[Vec3]) -> PacketLanes<W> {
        let n = dirs.len().min(W);
        let mut l = PacketLanes {
            inv: [[0.0; W]; 3],
            d: [[0.0; W]; 3],
            s: [[0.0; W]; 2],
            k: [[0; W]; 3],
        };
        for j in 0..W {
            let d = dirs[j.min(n - 1)];
            let r = ShearRay::new(o, d);
            for a in 0..3 {
                l.inv[a][j] = safe_inv(d[a]);
                l.d[a][j] = d[a];
                l.k[a][j] = r.k[a] as i32;
            }
            l.s[0][j] = r.s[0];
            l.s[1][j] = r.s[1];
        }
        l
    }
}

/// The watertight ray–triangle test of Woop, Benthin & Wald (2013), two-sided and
/// edge-inclusive; `(t, u, v)` for hits with `t_min < t < t_max`. Barycentrics as in [`Hit`]:
/// `p = (1−u−v)·v0 + u·v1 + v·v2`, the edge functions over their sum. The distance is the
/// plane's ([`plane_distance`], not the paper's), its range tested before the division (the
/// returned `t` may round onto an end of the range).
///
/// The corners are translated by the ray's origin, permuted and sheared ([`ShearRay`]) with the
/// same operations in every triangle, so a shared corner gives the same bits everywhere and a
/// shared edge's function in one triangle is exactly the negation of its function in the other:
/// no ray passes between them. Written without fused multiply-adds, which would break that
/// antisymmetry; the packet kernel in [`Bvh::occluded_bundle`] repeats it operation for operation.
#[inline(always)]
fn intersect(tri: &Tri, r: &ShearRay, t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
    let c = tri.coords();
    let [kx, ky, kz] = r.k;
    // Corner `i` in ray space: translated, permuted, sheared in x and y (its z is not needed:
    // see `plane_distance`).
    let corner = |i: usize| {
        // SAFETY: `ShearRay::new` makes every `k` below 3, so `3i + k < 9` for `i < 3`.
        let at = |k: usize| unsafe { *c.get_unchecked(3 * i + k) };
        let z = at(kz) - r.o[2];
        (
            (at(kx) - r.o[0]) + r.s[0] * z,
            (at(ky) - r.o[1]) + r.s[1] * z,
        )
    };
    let (x0, y0) = corner(0);
    let (x1, y1) = corner(1);
    let (x2, y2) = corner(2);
    let mut e0 = x1 * y2 - y1 * x2;
    let mut e1 = x2 * y0 - y2 * x0;
    let mut e2 = x0 * y1 - y0 * x1;
    if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
        [e0, e1, e2] = edges_f64([x0, x1, x2], [y0, y1, y2]);
    }
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return None;
    }
    let det = e0 + e1 + e2;
    if !(det != 0.0) {
        return None;
    }
    let (num, den) = plane_distance(tri, r.origin);
    let den = den.dot(r.dir);
    // `t = num/den`; the range is tested on `num` and `den` with the sign of `den` folded into
    // both (exact), so only hits pay the division, and a zero or NaN `den` fails.
    let sign = den.to_bits() & 0x8000_0000;
    let ts = f32::from_bits(num.to_bits() ^ sign);
    let dt = f32::from_bits(den.to_bits() ^ sign);
    if !(ts > t_min * dt && ts < t_max * dt) {
        return None;
    }
    let inv_det = 1.0 / det;
    Some((num / den, e1 * inv_det, e2 * inv_det))
}

/// The distance along a ray from `o` to the plane of `tri`, as `num / (n·d)`: returns `num =
/// (v0 − o)·n` and the normal `n = (v1 − v0) × (v2 − v0)`.
///
/// Woop et al. take the distance in ray space instead, as `Σ e_i·z_i / det`; that sum cancels
/// between terms of the size of the corners' distance from the origin cubed, so on triangles
/// much larger than the distance to the hit it fails outright: on a 2 × 20,000 wall 0.5 away,
/// 0.8% of the hemisphere's rays got a negative `t` and went through. The plane's distance errs
/// by a few ulp of `|v0 − o|` over the angle's cosine, as Möller–Trumbore's did. Only triangles
/// the ray passes through pay for it.
#[inline(always)]
fn plane_distance(tri: &Tri, o: Vec3) -> (f32, Vec3) {
    let n = (tri.v1 - tri.v0).cross(tri.v2 - tri.v0);
    ((tri.v0 - o).dot(n), n)
}

/// A traversal stack: `N` entries inline (uninitialized on purpose: zeroing 1 KB per ray showed
/// up at 4% of the profile), spilling into a heap vector past them, so that a tree deeper than
/// expected costs an allocation instead of lost children.
struct Stack<T: Copy, const N: usize> {
    inline: [std::mem::MaybeUninit<T>; N],
    sp: usize,
    spill: Vec<T>,
}

impl<T: Copy, const N: usize> Stack<T, N> {
    #[inline(always)]
    fn new(first: T) -> Self {
        let mut s = Stack {
            inline: [std::mem::MaybeUninit::uninit(); N],
            sp: 0,
            spill: Vec::new(),
        };
        s.push(first);
        s
    }

    #[inline(always)]
    fn push(&mut self, v: T) {
        if self.sp < N {
            self.inline[self.sp].write(v);
            self.sp += 1;
        } else {
            self.spill.push(v);
        }
    }

    /// Inline entries first, then the spilled ones: the order of visits changes only on the
    /// rare deep trees, and the hot path stays one compare (a closest hit prunes by distance,
    /// not by order, so every order gives the same answer).
    #[inline(always)]
    fn pop(&mut self) -> Option<T> {
        if self.sp > 0 {
            self.sp -= 1;
            // SAFETY: entries below `sp` were written before being counted.
            return Some(unsafe { self.inline[self.sp].assume_init() });
        }
        self.spill.pop()
    }
}

/// A triangle far larger than the mesh's typical one (a ground of side 10⁸ under objects of
/// size 1), held apart from the tree and tested in f64 ([`HugeSet`]).
#[derive(Clone, Copy, Debug)]
struct Huge {
    corners: [DVec3; 3],
    id: u32,
}

/// A node of [`HugeSet`]'s binary tree: a leaf holds `count > 0` triangles from `first`; an
/// inner node's children are the next node and node `first`.
#[derive(Clone, Copy, Debug)]
struct HugeNode {
    lo: DVec3,
    hi: DVec3,
    first: u32,
    count: u32,
}

/// The triangles far larger than the mesh's typical one, in a small binary tree of their own,
/// tested in f64.
///
/// In f32, the corners of such a triangle relative to a ray's origin round by ε times its size,
/// so a ray leaving a point on it must start about 64ε times its size away ([`Bvh::offset_distance`]):
/// 760 units at side 10⁸, past everything that stands on it, and the reference read the objects'
/// lowest vertices as open (BENCHMARKS, "The reference beside huge triangles"). In f64 the same
/// error is 2⁻²⁹ as large. Held apart: triangles whose extent is over [`HugeSet::RATIO`] times the
/// median's, when they are fewer than a quarter of the mesh. Meshes without any (every mesh of
/// ordinary proportions) trace exactly as before: one test of an empty list per query.
#[derive(Clone, Debug, Default)]
struct HugeSet {
    tris: Vec<Huge>,
    nodes: Vec<HugeNode>,
}

impl HugeSet {
    const RATIO: f32 = 4096.0;
    /// Triangles per leaf.
    const LEAF: usize = 4;

    fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    fn memory_bytes(&self) -> usize {
        self.tris.len() * std::mem::size_of::<Huge>()
            + self.nodes.len() * std::mem::size_of::<HugeNode>()
    }

    /// Takes the huge triangles out of `ids` (keeping the others' order) into a set.
    fn take_out(positions: &[Vec3], triangles: &[[u32; 3]], ids: &mut Vec<u32>) -> HugeSet {
        let extent = |k: u32| {
            let [a, b, c] = triangles[k as usize].map(|i| positions[i as usize]);
            (b - a)
                .abs()
                .max((c - a).abs())
                .max((c - b).abs())
                .max_element()
        };
        if ids.len() < 4 {
            return HugeSet::default();
        }
        // The median of a strided sample: the same answer on any thread count, and cheap.
        let stride = ids.len().div_ceil(65_536);
        let mut sample: Vec<f32> = ids.iter().step_by(stride).map(|&k| extent(k)).collect();
        let mid = sample.len() / 2;
        let median = *sample.select_nth_unstable_by(mid, f32::total_cmp).1;
        if median.is_nan() || median <= 0.0 {
            return HugeSet::default();
        }
        let limit = median * Self::RATIO;
        let found: Vec<u32> = ids.iter().copied().filter(|&k| extent(k) > limit).collect();
        if found.is_empty() || found.len() * 4 > ids.len() {
            return HugeSet::default();
        }
        let mut held = vec![false; triangles.len()];
        for &k in &found {
            held[k as usize] = true;
        }
        ids.retain(|&k| !held[k as usize]);
        let mut set = HugeSet {
            tris: found
                .into_iter()
                .map(|k| Huge {
                    corners: triangles[k as usize].map(|i| positions[i as usize].as_dvec3()),
                    id: k,
                })
                .collect(),
            nodes: Vec::new(),
        };
        set.tris.sort_unstable_by_key(|h| h.id);
        let n = set.tris.len();
        set.build(0, n);
        set
    }

    /// Appends the node over `tris[first..end]` and those below it (median splits of the
    /// centroids along the widest axis).
    fn build(&mut self, first: usize, end: usize) {
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for h in &self.tris[first..end] {
            for c in h.corners {
                (lo, hi) = (lo.min(c), hi.max(c));
            }
        }
        let at = self.nodes.len();
        self.nodes.push(HugeNode {
            lo,
            hi,
            first: first as u32,
            count: (end - first) as u32,
        });
        if end - first <= Self::LEAF {
            return;
        }
        let centre = |h: &Huge| h.corners[0] + h.corners[1] + h.corners[2];
        let (mut clo, mut chi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for h in &self.tris[first..end] {
            (clo, chi) = (clo.min(centre(h)), chi.max(centre(h)));
        }
        let axis = (chi - clo).max_position();
        let mid = (first + end) / 2;
        self.tris[first..end].select_nth_unstable_by(mid - first, |a, b| {
            centre(a)[axis]
                .total_cmp(&centre(b)[axis])
                .then(a.id.cmp(&b.id))
        });
        self.build(first, mid);
        let right = self.nodes.len() as u32;
        self.build(mid, end);
        self.nodes[at].first = right;
        self.nodes[at].count = 0;
    }

    /// Depth first over the nodes `enter` lets in, calling `leaf` on their triangles until it
    /// returns true; `state` is what both read and `leaf` changes (the nearest hit so far).
    fn walk<S>(
        &self,
        state: &mut S,
        enter: impl Fn(&S, &HugeNode) -> bool,
        mut leaf: impl FnMut(&mut S, &Huge) -> bool,
    ) {
        if self.is_empty() {
            return;
        }
        let mut stack = Stack::<u32, 64>::new(0);
        while let Some(i) = stack.pop() {
            let node = self.nodes[i as usize];
            if !enter(state, &node) {
                continue;
            }
            if node.count == 0 {
                stack.push(node.first);
                stack.push(i + 1);
                continue;
            }
            for h in &self.tris[node.first as usize..(node.first + node.count) as usize] {
                if leaf(state, h) {
                    return;
                }
            }
        }
    }

    /// The nearest triangle along the ray at `t_min < t < t_max` (`ANY`: the first found).
    fn hit<const ANY: bool>(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.is_empty() || t_max.is_nan() || t_min.is_nan() || t_max <= t_min {
            return None;
        }
        let (od, dd) = (o.as_dvec3(), d.as_dvec3());
        let inv = dd.recip();
        let mut best: Option<Hit> = None;
        self.walk(
            &mut best,
            |best, node| {
                let bound = best.map_or(t_max, |b| b.t);
                let (a, b) = ((node.lo - od) * inv, (node.hi - od) * inv);
                let near = a.min(b).max_element().max(t_min as f64);
                let far = a.max(b).min_element().min(bound as f64);
                // Slabs of a flat box give 0 · ∞ = NaN: such a box is entered (NaN fails
                // neither test), and the triangle test decides.
                near <= far
            },
            |best, h| {
                let bound = best.map_or(t_max, |b| b.t);
                let Some((t, u, v)) = intersect_f64(&h.corners, od, dd, t_min as f64, bound as f64)
                else {
                    return false;
                };
                // Rounded to f32, `t` may land on an end of the range: moved inside it (a
                // range with no f32 inside keeps the rounded value, still a hit).
                let t = (t as f32).max(t_min.next_up()).min(bound.next_down());
                if best.is_none_or(|b| t < b.t || (t == b.t && h.id < b.triangle)) {
                    *best = Some(Hit {
                        t,
                        triangle: h.id,
                        u: u as f32,
                        v: v as f32,
                    });
                    return ANY;
                }
                false
            },
        );
        best
    }

    /// The largest extent of the held-apart triangles that `p` lies on, 0 for none.
    fn scale_at(&self, p: Vec3) -> f64 {
        if !p.is_finite() {
            return 0.0;
        }
        let (pm, q) = (p.abs().max_element(), p.as_dvec3());
        let mut scale = 0f64;
        self.walk(
            &mut scale,
            |_, node| {
                let tol =
                    16.0 * f32::EPSILON as f64 * (pm as f64 + (node.hi - node.lo).max_element());
                q.cmpge(node.lo - tol).all() && q.cmple(node.hi + tol).all()
            },
            |scale, h| {
                let [a, b, c] = h.corners;
                let extent = (b - a)
                    .abs()
                    .max((c - a).abs())
                    .max((c - b).abs())
                    .max_element();
                let tol = 16.0 * f32::EPSILON as f64 * (pm as f64 + extent);
                let in_box =
                    q.cmpge(a.min(b).min(c) - tol).all() && q.cmple(a.max(b).max(c) + tol).all();
                if in_box && on_plane(p, pm, h.corners.map(|x| x.as_vec3())) {
                    *scale = scale.max(extent);
                }
                false
            },
        );
        scale
    }
}

/// [`intersect`] in f64, for the triangles held apart ([`Huge`]): the same permutation, shear,
/// edge functions and plane distance, so it too is watertight along shared edges.
fn intersect_f64(
    corners: &[DVec3; 3],
    o: DVec3,
    d: DVec3,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, f64, f64)> {
    // `d` is an f32 direction widened: its largest axis is the f32 ray's.
    let kz = dominant_axis(d.abs().as_vec3());
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    let (sx, sy) = (-d[kx] / d[kz], -d[ky] / d[kz]);
    let ray_space = |c: DVec3| {
        let z = c[kz] - o[kz];
        ((c[kx] - o[kx]) + sx * z, (c[ky] - o[ky]) + sy * z)
    };
    let [(x0, y0), (x1, y1), (x2, y2)] = corners.map(ray_space);
    let (e0, e1, e2) = (x1 * y2 - y1 * x2, x2 * y0 - y2 * x0, x0 * y1 - y0 * x1);
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return None;
    }
    let det = e0 + e1 + e2;
    if !(det != 0.0) {
        return None;
    }
    let [v0, v1, v2] = *corners;
    let n = (v1 - v0).cross(v2 - v0);
    let t = (v0 - o).dot(n) / n.dot(d);
    (t > t_min && t < t_max).then(|| (t, e1 / det, e2 / det))
}

/// Hands memory freed during a build in parts back to the system. The parts are built on
/// rayon's workers, and glibc keeps what they free in per-thread arenas that the bake after the
/// build does not reuse: on the 10M-triangle height field 240 MB stayed resident after the
/// build and the bake's peak grew by as much (157 instead of 136 B/triangle, BENCHMARKS
/// "Scale"). One trim after the build took 16 ms there; a trim per part cost 0.4–0.9 s
/// of faults on memory the next part asked for again.
fn release_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `malloc_trim` only returns free pages of the allocator's own heaps.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// The frame a mesh far from the world's origin is built in: its bounds' centre rounded to a
/// multiple of a power of two at least its extent, so that every corner less it is exact (checked,
/// else the world's frame); zero for a mesh within 16 extents of the origin, whose tree is then
/// the world's, bit for bit.
fn local_centre(positions: &[Vec3], lo: Vec3, hi: Vec3) -> Vec3 {
    use rayon::prelude::*;
    let extent = (hi - lo).max_element();
    let mid = (lo + hi) * 0.5;
    if !(extent > 0.0 && mid.is_finite()) || mid.abs().max_element() <= 16.0 * extent {
        return Vec3::ZERO;
    }
    let step = 2f32.powi(extent.log2().ceil() as i32);
    let centre = (mid / step).round() * step;
    let exact = positions
        .par_iter()
        .all(|&p| (p - centre).as_dvec3() == p.as_dvec3() - centre.as_dvec3());
    if exact {
        centre
    } else {
        Vec3::ZERO
    }
}

/// A tree node's runs: `ids` cut into two to eight runs of equal length, as few as hold at
/// most `part` each.
fn runs_of(ids: &[u32], part: usize) -> std::slice::Chunks<'_, u32> {
    let runs = ids.len().div_ceil(part).clamp(2, 8);
    ids.chunks(ids.len().div_ceil(runs))
}

/// Calls `leaf` with the runs of at most `part` triangles under `ids`, in the order
/// [`Bvh::append_runs`] appends them.
fn plan_runs<'a>(ids: &'a [u32], part: usize, leaf: &mut impl FnMut(&'a [u32])) {
    for run in runs_of(ids, part) {
        if run.len() <= part {
            leaf(run);
        } else {
            plan_runs(run, part, leaf);
        }
    }
}

/// The parts of a tree built in parts, in the order they are appended, built
/// [`PARTS_AT_ONCE`] at a time over the whole tree rather than per node: a node of five runs
/// built in pairs left one core idle for its fifth (BENCHMARKS, "Scale"). The groups depend
/// only on the plan, so the tree and the memory held are the same for any thread count.
struct Parts<'a> {
    positions: &'a [Vec3],
    triangles: &'a [[u32; 3]],
    leaves: Vec<&'a [u32]>,
    next: usize,
    built: std::collections::VecDeque<Bvh>,
}

impl Parts<'_> {
    /// The next part's tree, building the next group first when none is waiting.
    fn next(&mut self) -> Bvh {
        use rayon::prelude::*;
        if self.built.is_empty() {
            let end = (self.next + PARTS_AT_ONCE).min(self.leaves.len());
            let (positions, triangles) = (self.positions, self.triangles);
            let group: Vec<Bvh> = self.leaves[self.next..end]
                .par_iter()
                .map(|run| Bvh::part(positions, triangles, run))
                .collect();
            self.built.extend(group);
            self.next = end;
        }
        self.built
            .pop_front()
            .expect("a part for every planned run")
    }
}

/// The children any ray enters, as a mask of slots, from a node test's bits `8·r + c` (ray
/// `r` enters child `c`): the OR of the eight bytes.
#[inline(always)]
fn children_entered(entered: u64) -> u32 {
    let mut any = entered | entered >> 32;
    any |= any >> 16;
    any |= any >> 8;
    any as u32 & 0xff
}

/// The 8 × 8 bit matrix `x` (row `i` in byte `i`, column `j` in bit `j` of it) transposed
/// (Warren, "Hacker's Delight", 2nd ed., §7-3).
#[inline(always)]
fn transpose_bits_8x8(mut x: u64) -> u64 {
    let t = (x ^ (x >> 7)) & 0x00aa_00aa_00aa_00aa;
    x ^= t ^ (t << 7);
    let t = (x ^ (x >> 14)) & 0x0000_cccc_0000_cccc;
    x ^= t ^ (t << 14);
    let t = (x ^ (x >> 28)) & 0x0000_0000_f0f0_f0f0;
    x ^ t ^ (t << 28)
}

/// The 30-bit Morton code of triangle `k`'s centroid in the box `lo`–`hi`.
fn morton_of<'a>(
    positions: &'a [Vec3],
    triangles: &'a [[u32; 3]],
    lo: Vec3,
    hi: Vec3,
) -> impl Fn(u32) -> u32 + Sync + 'a {
    let code = morton_in(lo, hi);
    move |k: u32| {
        let c = triangles[k as usize]
            .iter()
            .map(|&i| positions[i as usize])
            .sum::<Vec3>()
            / 3.0;
        code(c)
    }
}

/// The 30-bit Morton code of a point in the box `lo`–`hi` (clamped to it; NaN to its corner).
fn morton_in(lo: Vec3, hi: Vec3) -> impl Fn(Vec3) -> u32 + Sync {
    let scale = (hi - lo).max(Vec3::splat(f32::MIN_POSITIVE)).recip() * 1023.0;
    move |p: Vec3| {
        let q = ((p - lo) * scale)
            .clamp(Vec3::ZERO, Vec3::splat(1023.0))
            .as_uvec3();
        let spread = |mut x: u32| {
            x = (x | (x << 16)) & 0x0300_00ff;
            x = (x | (x << 8)) & 0x0300_f00f;
            x = (x | (x << 4)) & 0x030c_30c3;
            (x | (x << 2)) & 0x0924_9249
        };
        spread(q.x) | (spread(q.y) << 1) | (spread(q.z) << 2)
    }
}

/// The indices of `points` in the order of a Morton curve over their bounds (ties by index),
/// for tracing receivers one after another: consecutive receivers then meet the same nodes and
/// triangles, which stay in cache. A mesh's own vertex order need not be spatial (a scan's or
/// a converter's often is not): on the 2M-triangle height field its eight-ray bundles traced
/// 2.4 M rays/s per core with the vertices shuffled, 4.5 in the file's row-major order and 4.9
/// in this order; the bunny's 17.0, 17.9 and 18.6 (Zen 5, 2026-12-24).
///
/// # Panics
/// With more than `u32::MAX` points (the index is kept in 32 bits of the sort key, and the
/// order must stay a permutation: the reference writes its outputs by it).
pub fn spatial_order(points: &[Vec3]) -> Vec<u32> {
    use rayon::prelude::*;
    assert!(
        points.len() <= u32::MAX as usize,
        "{} points: a spatial order indexes at most u32::MAX",
        points.len()
    );
    let (lo, hi) = crate::mesh::bounds_of(points);
    let code = morton_in(lo, hi);
    let mut keys: Vec<u64> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| (code(p) as u64) << 32 | i as u64)
        .collect();
    keys.par_sort_unstable();
    keys.into_par_iter().map(|k| k as u32).collect()
}

/// The indices of `triangles` with exact duplicates (the same three corner positions, in any
/// order) removed, keeping the lowest-numbered of each (see the module header for why), in the
/// order of `(order(k), hash of its corners, k)`.
///
/// One sort serves both ends: copies have the same corners, so the same `order` (a function of
/// the corners, such as the centroid's Morton code) and the same hash, and lie side by side; a
/// run of equal order and hash is checked corner by corner, so a hash collision keeps both
/// triangles. On the 10M-triangle height field, the dedup and the Morton sort done apart took
/// 0.50 and 0.57–0.68 s (BENCHMARKS, "Scale").
fn unique_triangles(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    order: impl Fn(u32) -> u32 + Sync,
) -> Vec<u32> {
    use rayon::prelude::*;
    use std::hash::{Hash, Hasher};
    let key = |k: u32| {
        let mut corners = triangles[k as usize].map(|i| {
            let p = positions[i as usize];
            // -0.0 and 0.0 are the same corner.
            [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f32::to_bits)
        });
        corners.sort_unstable();
        corners
    };
    let mut sorted: Vec<u128> = (0..triangles.len() as u32)
        .into_par_iter()
        .map(|k| {
            let mut h = rustc_hash::FxHasher::default();
            key(k).hash(&mut h);
            ((order(k) as u128) << 96) | ((h.finish() as u128) << 32) | k as u128
        })
        .collect();
    sorted.par_sort_unstable();
    let mut keep = Vec::with_capacity(sorted.len());
    let mut run = 0;
    while run < sorted.len() {
        let end = run
            + sorted[run..]
                .iter()
                .take_while(|e| *e >> 32 == sorted[run] >> 32)
                .count();
        if end - run == 1 {
            keep.push(sorted[run] as u32);
        } else {
            // Sorted by corners, then index: a triangle equal to the one before it is a later
            // copy.
            let mut group: Vec<([[u32; 3]; 3], u32)> = sorted[run..end]
                .iter()
                .map(|&e| (key(e as u32), e as u32))
                .collect();
            group.sort_unstable();
            keep.push(group[0].1);
            keep.extend(
                group
                    .windows(2)
                    .filter(|w| w[0].0 != w[1].0)
                    .map(|w| w[1].1),
            );
        }
        run = end;
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{uniform_sphere, Rng};

    /// A few thousand random triangles in a unit cube: a tree several levels deep.
    fn soup() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut rng = Rng::new(3, 0);
        let mut r = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let mut positions = Vec::new();
        for _ in 0..3000 {
            let c = r();
            positions.extend([c, c + r() * 0.05, c + r() * 0.05]);
        }
        let tris = (0..3000u32)
            .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
            .collect();
        (positions, tris)
    }

    /// A stack of two entries spills on every node: the answers must be those of the full stack
    /// (they used to be silently wrong, children dropped, when the fixed stack filled).
    #[test]
    fn a_full_traversal_stack_spills_instead_of_dropping_children() {
        let (positions, tris) = soup();
        let bvh = Bvh::new(&positions, &tris);
        let mut rng = Rng::new(5, 1);
        let (mut hits, mut spilled_packets) = (0, 0);
        for _ in 0..2000 {
            let o = Vec3::splat(0.5) + uniform_sphere([rng.next_f32(), rng.next_f32()]);
            let d = (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - o).normalize();
            let full = bvh.traverse::<false, false, STACK>(o, d, 0.0, f32::INFINITY);
            let tiny = bvh.traverse::<false, false, 2>(o, d, 0.0, f32::INFINITY);
            assert_eq!(full, tiny);
            let any_full = bvh.traverse::<true, false, STACK>(o, d, 0.0, 0.7).is_some();
            let any_tiny = bvh.traverse::<true, false, 1>(o, d, 0.0, 0.7).is_some();
            assert_eq!(any_full, any_tiny);
            hits += full.is_some() as u32;
            #[cfg(target_arch = "x86_64")]
            if simd() {
                let dirs: Vec<Vec3> = (0..16)
                    .map(|k| (d + uniform_sphere([k as f32 / 16.0, 0.3]) * 0.2).normalize())
                    .collect();
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                let (a, b) = unsafe {
                    (
                        bvh.occluded_packet_avx2::<STACK>(o, &dirs[..8], 0.0, 0.7),
                        bvh.occluded_packet_avx2::<1>(o, &dirs[..8], 0.0, 0.7),
                    )
                };
                assert_eq!(a, b);
                if avx512() {
                    // SAFETY: the CPU supports AVX-512F and DQ and BMI2 besides, checked just
                    // above.
                    let (a, b) = unsafe {
                        (
                            bvh.occluded_packet_avx512::<STACK>(o, &dirs, 0.0, 0.7),
                            bvh.occluded_packet_avx512::<1>(o, &dirs, 0.0, 0.7),
                        )
                    };
                    assert_eq!(a, b);
                }
                spilled_packets += 1;
            }
        }
        assert!(
            hits > 200,
            "only {hits} rays hit: the test shoots past the soup"
        );
        let _ = spilled_packets;
    }

    /// Each packet kernel the CPU can run (not only the one [`Bvh::occluded_bundle`] picks)
    /// answers every lane as the single-ray traversal does: packets of 1 to 16 rays, coherent
    /// and scattered, bounded and not, from points in the soup and from its corners, and rays
    /// aimed exactly at corners, where the edge functions round to zero and the exact `f64`
    /// fallback decides.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn every_packet_kernel_answers_as_single_rays() {
        let (positions, tris) = soup();
        let bvh = Bvh::new(&positions, &tris);
        let mut rng = Rng::new(9, 4);
        let (mut rays, mut blocked, mut exact_cases) = (0usize, 0usize, 0usize);
        for trial in 0..3000 {
            let size = 1 + trial % 16;
            let o = if trial % 3 == 0 {
                positions[rng.next_u64() as usize % positions.len()]
            } else {
                Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32())
            };
            let axis = uniform_sphere([rng.next_f32(), rng.next_f32()]);
            let spread = [0.05, 0.3, 2.0][trial % 3];
            let dirs: Vec<Vec3> = (0..size)
                .map(|k| {
                    if trial % 5 == 0 && k % 2 == 0 {
                        // Through a corner of the soup, exactly.
                        exact_cases += 1;
                        positions[rng.next_u64() as usize % positions.len()] - o
                    } else {
                        let u = uniform_sphere([rng.next_f32(), rng.next_f32()]);
                        (axis + u * spread).normalize_or(axis)
                    }
                })
                .collect();
            let t_max = [f32::INFINITY, 0.2, 1.0][trial % 3];
            let t_min = if trial % 7 == 0 { 1e-3 } else { 0.0 };
            let expect: u32 = dirs
                .iter()
                .enumerate()
                .map(|(k, &d)| {
                    let hit = bvh
                        .traverse::<true, false, STACK>(o, d, t_min, t_max)
                        .is_some();
                    (hit as u32) << k
                })
                .sum();
            rays += size;
            blocked += expect.count_ones() as usize;
            if !simd() {
                continue;
            }
            let mut eight = 0;
            for (c, chunk) in dirs.chunks(8).enumerate() {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                eight |=
                    unsafe { bvh.occluded_packet_avx2::<STACK>(o, chunk, t_min, t_max) } << (8 * c);
            }
            assert_eq!(eight, expect, "AVX2 packet, trial {trial}");
            if avx512() {
                // SAFETY: the CPU supports AVX-512F and DQ and BMI2 besides, checked just above.
                let sixteen =
                    unsafe { bvh.occluded_packet_avx512::<STACK>(o, &dirs, t_min, t_max) };
                assert_eq!(sixteen, expect, "AVX-512 packet, trial {trial}");
            }
        }
        assert!(
            blocked > rays / 10 && blocked < rays * 9 / 10,
            "{blocked} of {rays} rays blocked: the test does not exercise both answers"
        );
        assert!(exact_cases > 1000);
    }

    /// A ray on the line of an edge, to within f32's rounding of the edge function, is decided
    /// by the exact `f64` sign in every kernel: along +z from the origin, the edge from
    /// `(1+ε, 1+2ε)` to `(−1, −(1+ε))` has the function `−ε²`, which rounds to 0 in `f32`, where
    /// the two other edges of the triangle with `(1, −1)` are positive. In `f32` alone the ray
    /// would hit that triangle; exactly, it passes beside it and hits its neighbour across the
    /// edge, `(−1, 1)`.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn a_ray_along_an_edge_is_decided_by_its_exact_sign_in_every_kernel() {
        let e = f32::EPSILON;
        let (x1, y1, x2, y2) = (1.0 + e, 1.0 + 2.0 * e, -1.0f32, -(1.0 + e));
        assert_eq!(
            x1 * y2 - y1 * x2,
            0.0,
            "the edge function must round to zero"
        );
        let positions = [
            Vec3::new(x1, y1, 1.0),
            Vec3::new(x2, y2, 1.0),
            Vec3::new(1.0, -1.0, 1.0),
            Vec3::new(-1.0, 1.0, 1.0),
        ];
        let mut rng = Rng::new(1, 1);
        let dirs: Vec<Vec3> = (0..16)
            .map(|k| {
                if k % 3 == 0 {
                    Vec3::Z
                } else {
                    (Vec3::Z + 0.5 * uniform_sphere([rng.next_f32(), rng.next_f32()])).normalize()
                }
            })
            .collect();
        for (tris, along) in [(vec![[0, 1, 2]], false), (vec![[0, 1, 3]], true)] {
            let bvh = Bvh::new(&positions, &tris);
            let o = Vec3::ZERO - bvh.centre;
            assert_eq!(
                bvh.traverse::<true, false, STACK>(o, Vec3::Z, 0.0, 2.0)
                    .is_some(),
                along
            );
            let expect: u32 = dirs
                .iter()
                .enumerate()
                .map(|(k, &d)| {
                    (bvh.traverse::<true, false, STACK>(o, d, 0.0, 2.0).is_some() as u32) << k
                })
                .sum();
            if !simd() {
                continue;
            }
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            let eight = unsafe {
                bvh.occluded_packet_avx2::<STACK>(o, &dirs[..8], 0.0, 2.0)
                    | bvh.occluded_packet_avx2::<STACK>(o, &dirs[8..], 0.0, 2.0) << 8
            };
            assert_eq!(eight, expect, "AVX2, triangles {tris:?}");
            if avx512() {
                // SAFETY: the CPU supports AVX-512F and DQ and BMI2 besides, checked just above.
                let sixteen = unsafe { bvh.occluded_packet_avx512::<STACK>(o, &dirs, 0.0, 2.0) };
                assert_eq!(sixteen, expect, "AVX-512, triangles {tris:?}");
            }
        }
    }

    /// A ray from a NaN or infinite origin, or along a NaN direction, hits nothing on every
    /// path: the portable traversal used to enter every slot of a node for it and panic on an
    /// empty one.
    #[test]
    fn rays_that_are_not_finite_hit_nothing_on_every_path() {
        let (positions, tris) = soup();
        let bvh = Bvh::new(&positions, &tris);
        let bad = [
            (Vec3::splat(f32::NAN), Vec3::Y),
            (Vec3::new(0.5, f32::INFINITY, 0.5), -Vec3::Y),
            (Vec3::splat(0.5), Vec3::new(f32::NAN, 1.0, 0.0)),
        ];
        for (o, d) in bad {
            assert_eq!(
                bvh.traverse::<true, false, STACK>(o, d, 0.0, f32::INFINITY),
                None
            );
            assert_eq!(
                bvh.traverse::<false, false, STACK>(o, d, 0.0, f32::INFINITY),
                None
            );
            assert!(!bvh.occluded(o, d, 0.0, f32::INFINITY));
            assert_eq!(bvh.closest_hit(o, d, 0.0, f32::INFINITY), None);
            for n in [1, 8, 16] {
                let mut out = vec![true; n];
                bvh.occluded_bundle(o, &vec![d; n], 0.0, f32::INFINITY, &mut out);
                assert!(out.iter().all(|&b| !b), "{o} {d}, bundle of {n}");
            }
        }
    }

    /// The bit transpose the eight-ray kernel reads its node test with: bit `8i + j` goes to
    /// `8j + i`, for every bit, and twice is the identity.
    #[test]
    fn bit_transpose_moves_every_bit_to_its_mirror() {
        for i in 0..8 {
            for j in 0..8 {
                assert_eq!(transpose_bits_8x8(1 << (8 * i + j)), 1 << (8 * j + i));
            }
        }
        let mut rng = Rng::new(4, 4);
        for _ in 0..100 {
            let x = rng.next_u64();
            assert_eq!(transpose_bits_8x8(transpose_bits_8x8(x)), x);
        }
    }

    /// A tree built in parts (here of at most 200 triangles: two levels of runs under the root)
    /// answers every query as the tree built whole: the same occlusion and the same nearest
    /// distance, every triangle in exactly one leaf, every box around what it holds.
    #[test]
    fn a_tree_built_in_parts_answers_as_the_whole_tree() {
        let (positions, mut tris) = soup();
        // Copies (corners in another order) of every tenth triangle: both trees hold each once.
        let copies: Vec<[u32; 3]> = tris
            .iter()
            .step_by(10)
            .map(|&[a, b, c]| [c, a, b])
            .collect();
        tris.extend(copies);
        let whole = Bvh::new(&positions, &tris);
        let parts = Bvh::with_parts(&positions, &tris, 200);
        parts.validate();
        assert_eq!(whole.triangle_count(), 3000);
        assert_eq!(parts.triangle_count(), 3000);
        let mut held = parts.tri_ids.clone();
        held.sort_unstable();
        assert_eq!(
            held,
            (0..3000).collect::<Vec<u32>>(),
            "the lowest-numbered copy is kept"
        );
        // Built in runs along a Morton curve, the leaves hold the triangles in another order.
        assert_ne!(parts.tri_ids, whole.tri_ids, "no parts were built");
        let mut rng = Rng::new(9, 2);
        let mut hits = 0;
        for _ in 0..4000 {
            let o = Vec3::splat(0.5) + uniform_sphere([rng.next_f32(), rng.next_f32()]);
            let d = (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - o).normalize();
            let (a, b) = (
                whole.closest_hit(o, d, 0.0, f32::INFINITY),
                parts.closest_hit(o, d, 0.0, f32::INFINITY),
            );
            assert_eq!(a.map(|h| h.t), b.map(|h| h.t));
            assert_eq!(
                whole.occluded(o, d, 0.0, 0.7),
                parts.occluded(o, d, 0.0, 0.7)
            );
            let dirs: Vec<Vec3> = (0..8)
                .map(|k| (d + uniform_sphere([k as f32 / 8.0, 0.3]) * 0.2).normalize())
                .collect();
            let (mut x, mut y) = ([false; 8], [false; 8]);
            whole.occluded_bundle(o, &dirs, 0.0, 0.7, &mut x);
            parts.occluded_bundle(o, &dirs, 0.0, 0.7, &mut y);
            assert_eq!(x, y);
            hits += a.is_some() as u32;
        }
        assert!(hits > 400, "only {hits} rays hit");
    }

    /// A ground of side 10⁸ under a soup of small triangles is held apart and traced in f64:
    /// a point on it moves by a hair (f32's bound would be 64ε · 10⁸ ≈ 760 units), rays from
    /// just above it meet it going down and miss it going up, single rays, bundles and closest
    /// hits agree, and a ground of side 50 stays in the tree.
    #[test]
    fn huge_triangles_are_held_apart_and_traced_in_f64() {
        let (mut positions, mut tris) = soup();
        let n = positions.len() as u32;
        let h = 5e7f32;
        positions.extend([
            Vec3::new(-h, 0.0, -h),
            Vec3::new(h, 0.0, -h),
            Vec3::new(h, 0.0, h),
            Vec3::new(-h, 0.0, h),
        ]);
        tris.extend([[n, n + 2, n + 1], [n, n + 3, n + 2]]);
        let bvh = Bvh::new(&positions, &tris);
        bvh.validate();
        assert_eq!(bvh.huge.tris.len(), 2);
        assert_eq!(bvh.triangle_count(), 3002);
        let foot = Vec3::new(-2.25, 0.0, 1.5);
        let offset = bvh.offset_distance(foot);
        assert!(offset > 0.0 && offset < 1e-5, "offset {offset}");
        let origin = bvh.offset_origin(foot, Vec3::Y);
        let mut rng = Rng::new(4, 1);
        let (mut down, mut up) = (0, 0);
        for _ in 0..2000 {
            let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
            let single = bvh.occluded(origin, d, 0.0, f32::INFINITY);
            let closest = bvh.closest_hit(origin, d, 0.0, f32::INFINITY);
            assert_eq!(single, closest.is_some(), "{d}");
            let mut bundle = [false];
            bvh.occluded_bundle(origin, &[d], 0.0, f32::INFINITY, &mut bundle);
            assert_eq!(bundle[0], single);
            if d.y < -1e-3 {
                let hit = closest.expect("the ground below");
                assert!(hit.triangle >= 3000, "{d}: triangle {}", hit.triangle);
                assert!((hit.t * -d.y - origin.y).abs() < 1e-6 * hit.t.max(1.0));
                down += 1;
            } else if d.y > 1e-3 && closest.is_some_and(|h| h.triangle >= 3000) {
                up += 1;
            }
        }
        assert!(down > 900, "{down} rays went down");
        assert_eq!(up, 0, "rays going up met the ground");
        // Bounded rays stop short of it.
        assert!(!bvh.occluded(origin, -Vec3::Y, 0.0, origin.y * 0.5));
        // Fifty units across is not huge beside the soup's triangles (about 0.05).
        let mut small = positions.clone();
        for p in &mut small[n as usize..] {
            *p = *p / h * 25.0;
        }
        assert!(Bvh::new(&small, &tris).huge.is_empty());
    }

    /// A mesh 10⁴ from the origin is built in its own frame: a vertex 2 mm above a ground there
    /// (two f32 ulps) sees the ground below it, where an offset taken in world coordinates
    /// (8ε · 10⁴, about 10 mm) started its rays under the ground.
    #[test]
    fn a_mesh_far_from_the_origin_is_traced_in_its_own_frame() {
        let at = Vec3::new(1e4, 1e4, 1e4);
        let corner = at + Vec3::new(0.5, 0.002, 0.5);
        let positions = vec![
            at + Vec3::new(-3.0, 0.0, -3.0),
            at + Vec3::new(3.0, 0.0, -3.0),
            at + Vec3::new(3.0, 0.0, 3.0),
            at + Vec3::new(-3.0, 0.0, 3.0),
            corner,
            corner + Vec3::new(0.1, 0.1, 0.0),
            corner + Vec3::new(0.0, 0.1, 0.1),
        ];
        let bvh = Bvh::new(&positions, &[[0, 2, 1], [0, 3, 2], [4, 5, 6]]);
        assert_ne!(bvh.centre, Vec3::ZERO);
        assert!(
            corner.y - at.y > 0.0,
            "the corner lies above the ground in f32"
        );
        let mut rng = Rng::new(2, 7);
        let dirs: Vec<Vec3> = (0..64)
            .map(|_| {
                let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
                Vec3::new(d.x, -d.y.abs().max(0.05), d.z).normalize()
            })
            .collect();
        let mut hit = vec![false; dirs.len()];
        bvh.occluded_bundle_from_corner(corner, -Vec3::Y, &dirs, 0.0, f32::INFINITY, &mut hit);
        assert!(
            hit.iter().all(|&h| h),
            "{} of 64 rays down missed the ground",
            hit.iter().filter(|h| !**h).count()
        );
        // Near the origin the frame is the world's, so trees and answers are as before.
        let near: Vec<Vec3> = positions.iter().map(|&p| p - at).collect();
        assert_eq!(
            Bvh::new(&near, &[[0, 2, 1], [0, 3, 2], [4, 5, 6]]).centre,
            Vec3::ZERO
        );
    }

    #[test]
    fn local_scale_is_the_largest_triangle_extent_through_the_point() {
        let positions = vec![
            Vec3::ZERO,
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 10.0),
            Vec3::new(1e6, 0.0, 0.0),
            Vec3::new(1e6 + 1.0, 0.0, 0.0),
            Vec3::new(1e6, 1.0, 0.0),
        ];
        let bvh = Bvh::new(&positions, &[[0, 1, 2], [3, 4, 5]]);
        // Extent: the largest coordinate span of an edge.
        assert_eq!(bvh.local_scale(Vec3::new(1.0, 0.0, 1.0)), 10.0);
        assert_eq!(bvh.local_scale(Vec3::new(1e6 + 0.25, 0.25, 0.0)), 1.0);
        assert_eq!(
            bvh.local_scale(Vec3::new(1.0, 0.5, 1.0)),
            0.0,
            "off the plane"
        );
        assert_eq!(
            bvh.local_scale(Vec3::new(11.0, 0.0, 1.0)),
            0.0,
            "outside the box"
        );
        // Beside a huge axis-aligned triangle, a point a hair above it is not on it: its own
        // coordinates' rounding counts, not the corners' size.
        let ground = [
            Vec3::new(-2e5, 0.0, -2e5),
            Vec3::new(2e5, 0.0, -2e5),
            Vec3::new(0.0, 0.0, 2e5),
        ];
        let bvh = Bvh::new(&ground, &[[0, 2, 1]]);
        assert_eq!(bvh.local_scale(Vec3::new(0.3, 0.0, 0.1)), 4e5);
        assert_eq!(bvh.local_scale(Vec3::new(0.3, 0.003, 0.1)), 0.0);
        // Tilted, the corners' rounding reaches off the plane again: a point within it is on.
        let tilted = ground.map(|q| Vec3::new(q.x, 0.5 * q.z, q.z));
        let bvh = Bvh::new(&tilted, &[[0, 2, 1]]);
        assert_eq!(bvh.local_scale(Vec3::new(0.3, 0.05 + 1e-3, 0.1)), 4e5);
    }
}
