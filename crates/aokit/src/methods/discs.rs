//! Surface elements: dynamic ambient occlusion from oriented discs, with a disc hierarchy.
//!
//! This work is based on:
//! - M. Bunnell, "Dynamic Ambient Occlusion and Indirect Lighting", GPU Gems 2, ch. 14, 2005
//!   (the report's §3.1);
//! - J. Hoberock & Y. Jia, "High-Quality Ambient Occlusion", GPU Gems 3, ch. 12, 2007 (the
//!   front-face form factor).
//!
//! Elements (§3.1.1): one disc per vertex at the vertex position, with the area-weighted normal of
//! its faces and a third of their area. Shadow of emitter E on receiver R, the book's listing form
//! (ERRATA: the printed eq. 10 is a typo), with `v = (p_E − p_R)/r`:
//! `(1 − 1/sqrt(1 + (A_E/π)/r²)) · sat(n_E·v) · sat(4·n_R·v)` — the disc's solid angle over 2π,
//! cast from the emitter's back face, which assumes closed meshes. The `frontface` form uses the
//! GPU Gems 3 form factor `A·cosθ_E·cosθ_R/(π r² + A)` with `cosθ_E = sat(−n_E·v)` instead.
//!
//! Passes (§3.1.3): `A⁽⁰⁾ = 1`, `A_R⁽ᵏ⁾ = sat(1 − Σ_E shadow(E→R)·A_E⁽ᵏ⁻¹⁾)`, the emitter's previous
//! accessibility. Odd passes over-darken, even ones over-brighten. Schemes (`combine`): `last` (the
//! final pass), `average` (mean of the last two passes, as public ports do with passes 1 and 2),
//! and `damped` (each pass moves halfway to the next iterate, `A⁽ᵏ⁾ = ½A⁽ᵏ⁻¹⁾ + ½·sat(1 − S·A⁽ᵏ⁻¹⁾)`,
//! which converges to the fixed point of the iteration instead of oscillating around it).
//! Bent normal: `normalize(n_R − Σ shadow·A_E·v)`.
//!
//! Hierarchy (§3.1.2): a binary tree by median splits of the element positions, leaves of up to
//! four elements; a parent is a disc with the summed area, the area-weighted normal and centroid,
//! and the area-weighted mean accessibility of its elements. A receiver uses a parent as one
//! emitter when `r² ≥ threshold · max(A/π, ρ²)` (ρ: the radius of a sphere about the centroid
//! holding the parent's elements) and the parent does not contain the receiver; otherwise it
//! descends. Public ports use `r² ≥ 4·A/π`; the ρ term keeps the test honest for curved or
//! stretched clusters — after a deformation, refitted (not rebuilt) clusters stretch, and on a
//! strongly twisted mesh it measured clearly closer to a rebuilt tree than the area test alone
//! (a one-off measurement, not kept in BENCHMARKS.md). Default threshold 4, the "within 4 areas" rule; the `realtime` preset,
//! threshold 1, is much faster per frame at a somewhat larger error (both measured on the
//! deforming bunny: BENCHMARKS.md, section "Surface elements (Bunnell discs), 2026-12-12");
//! larger values approach brute force.
//!
//! Measured choices (RMSE against the reference, `bench/discs.sh`; BENCHMARKS.md, section
//! "Surface elements (Bunnell discs), 2026-12-12"): at two passes the listing (back-face) form
//! beats the front-face form on every mesh measured, the open teapot included, so it is the
//! default (homer is the one mesh where the front-face form's single pass does better). Two
//! passes keeping the second (`last`) is best or nearly so on every mesh but the teapot (on the
//! bunny it beats one pass, the average of passes 1 and 2, three passes and eight damped
//! passes); the teapot prefers one pass.
//!
//! Deviations: elements of vertices that no face uses have zero area (they neither cast nor
//! receive; their value is 1). `max_distance` drops emitters whose centre lies beyond it; a
//! parent disc is used whole only when all its elements lie within it.
//!
//! Known limit: the listing's back-face form assumes the outside of closed meshes, so surfaces
//! seen from inside (a room, the inside of a closed box: every face turned towards the receiver)
//! cast nothing and read 1 (tested); the front-face form in one pass darkens there, but on an
//! eight-vertex box only partly, the elements being too coarse (not kept in BENCHMARKS.md). On an
//! open unit box seen from inside (a cup: 337 vertices, normals inwards) the RMSE against the
//! 1,024-ray reference is 0.78, the front-face form's 0.61, where the light sphere reads 0.035
//! and hemispherical rasterization 0.003 (one run, 2026-12-24). Use the reference, the light
//! sphere or hemispherical rasterization for interiors.
//!
//! # Example
//!
//! A ball resting on a floor: the floor darkens under the ball and stays open at its corner.
//!
//! ```
//! use aokit::method::{no_progress, Params, Receivers};
//! use aokit::{mesh::shapes, registry, scene::Scene};
//! use glam::Vec3;
//!
//! let floor = shapes::plane_grid(Vec3::ZERO, 2.0, 16);
//! let ball = shapes::uv_sphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 12, 24);
//! let scene = Scene::from_meshes(vec![floor, ball]);
//! let method = registry::create("discs", &Params::parse_list("").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let v = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap().visibility;
//! let world = scene.world();
//! let at = |p: Vec3| (0..v.len()).min_by(|&i, &j| {
//!     world.positions[i].distance(p).total_cmp(&world.positions[j].distance(p))
//! }).unwrap();
//! let (under, corner) = (v[at(Vec3::new(0.25, 0.0, 0.0))], v[at(Vec3::new(2.0, 0.0, 2.0))]);
//! assert!(under + 0.2 < corner, "{under} under the ball, {corner} at the corner");
//! ```

use crate::error::{Error, Result};
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling, SurveyRow,
};
use crate::scene::Scene;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::PI;

pub static INFO: MethodInfo = MethodInfo {
    name: "discs",
    title: "Surface elements with a disc hierarchy (Bunnell)",
    paper: "Bunnell 2005, GPU Gems 2 ch. 14 (report §3.1); Hoberock & Jia 2007, GPU Gems 3 ch. 12",
    receivers: &[ReceiverKind::Vertices],
    params: DiscSettings::PARAMS,
    presets: &[
        Preset {
            name: "1pass",
            params: "passes=1",
            compare: true,
        },
        // The back-face listing form assumes closed meshes; open one-sided surfaces (a ground
        // plane) cast nothing with it. The report compares both.
        Preset {
            name: "frontface",
            params: "form=frontface",
            compare: true,
        },
        Preset {
            name: "default",
            params: "",
            compare: true,
        },
        Preset {
            name: "realtime",
            params: "threshold=1",
            compare: true,
        },
    ],
    inter_object: false,
    survey: Some(SurveyRow {
        section: "3.1",
        family: "vertex",
        p: "≪",
        i: "+",
        s: "+",
        d: "+",
    }),
    complexity: "O(n_v log n_v)",
    scaling: Scaling::Vertices,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.065),
        points: None,
        pixels: None,
        limits: &[
            crate::method::KnownLimit {
                class: "hidden-interior",
                receivers: ReceiverKind::Vertices,
                rmse: 0.107,
                why:
                    "the form factor assumes the outside of closed meshes: enclosed parts, and any surface seen from inside (a room, the inside of a cup or box), read open",
            },
            crate::method::KnownLimit {
                class: "open-shell",
                receivers: ReceiverKind::Vertices,
                rmse: 0.087,
                why: "back-face form factor on single-sided open shells",
            },
            crate::method::KnownLimit {
                class: "rigid-objects",
                receivers: ReceiverKind::Vertices,
                rmse: 0.092,
                why: "objects in contact: nearby discs count without the visibility between them",
            },
            crate::method::KnownLimit {
                class: "ground-plane",
                receivers: ReceiverKind::Vertices,
                rmse: 0.445,
                why: "large coplanar ground elements against small objects over-darken",
            },
            // The classes of eval::classes, measured on their reporting members.
            crate::method::KnownLimit {
                class: "touching-parts",
                receivers: ReceiverKind::Vertices,
                rmse: 0.316,
                why: "parts that touch and stack: the faces pressed together and a ground's large elements count without the visibility between them",
            },
            crate::method::KnownLimit {
                class: "deep-cavity",
                receivers: ReceiverKind::Vertices,
                rmse: 0.128,
                why: "deep narrow slots: the walls' discs shadow each other without the visibility between them, too dark at the bottom",
            },
            crate::method::KnownLimit {
                class: "enclosed-parts",
                receivers: ReceiverKind::Vertices,
                rmse: 0.127,
                why: "the form factor assumes the outside of closed meshes: teeth and eyeballs inside a head read open",
            },
            crate::method::KnownLimit {
                class: "open-shells",
                receivers: ReceiverKind::Vertices,
                rmse: 0.115,
                why: "back-face form factor on single-sided open shells",
            },
        ],
    },
};

crate::choices! {
    /// How the per-element shadow is computed.
    pub enum ShadowForm {
        /// Bunnell's listing: solid angle of the emitter disc, cast from its back face.
        Bunnell = "bunnell",
        /// Hoberock & Jia's disc form factor, cast from the emitter's front face.
        FrontFace = "frontface",
    }
}

crate::choices! {
    /// How the passes combine into the result.
    pub enum Combine {
        Last = "last",
        Average = "average",
        Damped = "damped",
    }
}

crate::settings! {
    /// Settings of the disc method.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct DiscSettings for "discs" {
        passes: u32 = "2", "shadow passes", valid "in 1..=16" if |v| (1..=16).contains(v);
        /// `last` was measured best with two passes (see the module header).
        combine: Combine = "last", "last | average (of the last two passes) | damped";
        form: ShadowForm = "bunnell", "bunnell (back-face solid angle, closed meshes) | frontface (GPU Gems 3 form factor)";
        threshold: f32 = "4", "use a parent disc when r² ≥ threshold·max(A/π, radius²); larger is slower and more exact",
            valid "non-negative" if |v| *v >= 0.0, applies "brute=false" if |s| !s.brute;
        brute: bool = "false", "true: every element against every element, O(n²)";
        max_distance: f32 = "inf", "emitters farther than this are ignored (a parent disc counts whole only when all of it lies within)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
    }
}

const LEAF_SIZE: usize = 4;

/// Where an emitter seen by [`DiscSolver::visit`] comes from.
#[derive(Clone, Copy)]
enum Source {
    Element(usize),
    Node(usize),
}
const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, Copy, Default)]
struct TreeNode {
    /// Range of `order` this node covers.
    first: u32,
    count: u32,
    /// Children (`NONE` for a leaf); children follow their parent in `nodes`.
    left: u32,
    right: u32,
    pos: Vec3,
    nrm: Vec3,
    area: f32,
    /// Radius of a sphere around `pos` holding every element position of the node.
    radius: f32,
    access: f32,
}

/// The elements, the hierarchy and the pass buffers of one mesh; reusable frame after frame.
///
/// Elements are stored in the tree's leaf order (element `k` is vertex `order[k]`), so a leaf's
/// elements are contiguous and receivers are processed in an order that keeps the tree warm in
/// cache. Only vertices with area (used by a face) are elements.
#[derive(Debug, Clone)]
pub struct DiscSolver {
    pub settings: DiscSettings,
    triangles: Vec<[u32; 3]>,
    vertex_count: usize,
    pos: Vec<Vec3>,
    nrm: Vec<Vec3>,
    area: Vec<f32>,
    /// Vertex of each element, and each vertex's element (`NONE` if it has none).
    order: Vec<u32>,
    rank: Vec<u32>,
    nodes: Vec<TreeNode>,
    /// Per-vertex accumulators for recomputing elements.
    acc_nrm: Vec<Vec3>,
    acc_area: Vec<f32>,
    /// Accessibility per element: this pass, the pass before, and the one before that.
    prev: Vec<f32>,
    next: Vec<f32>,
    older: Vec<f32>,
    bent: Vec<Vec3>,
    /// Per-vertex results.
    out_visibility: Vec<f32>,
    out_bent: Vec<Vec3>,
}

/// The listing-form or front-face shadow of an emitter disc (`pe`, `ne`, area `ae`) on a receiver
/// at `pr` with normal `nr`. Returns the shadow and the unit direction to the emitter.
#[inline]
pub fn shadow(form: ShadowForm, pr: Vec3, nr: Vec3, pe: Vec3, ne: Vec3, ae: f32) -> (f32, Vec3) {
    let d = pe - pr;
    let r2 = d.length_squared();
    if r2.is_nan() || r2 <= 0.0 || ae.is_nan() || ae <= 0.0 {
        return (0.0, Vec3::ZERO);
    }
    let v = d / r2.sqrt();
    let s = match form {
        ShadowForm::Bunnell => {
            let solid = 1.0 - 1.0 / (1.0 + ae / PI / r2).sqrt();
            solid * ne.dot(v).clamp(0.0, 1.0) * (4.0 * nr.dot(v)).clamp(0.0, 1.0)
        }
        ShadowForm::FrontFace => {
            ae * (-ne.dot(v)).clamp(0.0, 1.0) * nr.dot(v).clamp(0.0, 1.0) / (PI * r2 + ae)
        }
    };
    (s, v)
}

impl DiscSolver {
    /// Elements and hierarchy for a mesh (positions, triangles).
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]], settings: DiscSettings) -> DiscSolver {
        let n = positions.len();
        let mut s = DiscSolver {
            settings,
            triangles: triangles.to_vec(),
            vertex_count: n,
            pos: Vec::new(),
            nrm: Vec::new(),
            area: Vec::new(),
            order: Vec::new(),
            rank: vec![NONE; n],
            nodes: Vec::new(),
            acc_nrm: vec![Vec3::ZERO; n],
            acc_area: vec![0.0; n],
            prev: Vec::new(),
            next: Vec::new(),
            older: Vec::new(),
            bent: Vec::new(),
            out_visibility: vec![1.0; n],
            out_bent: vec![Vec3::ZERO; n],
        };
        s.accumulate(positions);
        let mut order: Vec<u32> = (0..n as u32)
            .filter(|&i| s.acc_area[i as usize] > 0.0)
            .collect();
        if !order.is_empty() {
            let len = order.len();
            s.build(positions, &mut order, 0, len);
        }
        for (k, &v) in order.iter().enumerate() {
            s.rank[v as usize] = k as u32;
        }
        let m = order.len();
        s.order = order;
        s.pos = vec![Vec3::ZERO; m];
        s.nrm = vec![Vec3::ZERO; m];
        s.area = vec![0.0; m];
        s.prev = vec![1.0; m];
        s.next = vec![1.0; m];
        s.older = vec![1.0; m];
        s.bent = vec![Vec3::ZERO; m];
        s.gather_elements(positions);
        s.refit();
        s
    }

    /// New vertex positions (same topology): elements recomputed, the tree refitted; nothing
    /// is allocated. The tree's membership is fixed at build time: a vertex that had no area
    /// then stays without an element.
    pub fn update(&mut self, positions: &[Vec3]) {
        assert_eq!(
            positions.len(),
            self.vertex_count,
            "one position per vertex"
        );
        self.accumulate(positions);
        self.gather_elements(positions);
        self.refit();
    }

    /// Per-vertex area-weighted normals and areas (a third of each face) from the faces.
    fn accumulate(&mut self, positions: &[Vec3]) {
        self.acc_nrm.iter_mut().for_each(|n| *n = Vec3::ZERO);
        self.acc_area.iter_mut().for_each(|a| *a = 0.0);
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let cross = (b - a).cross(c - a);
            let third = cross.length() / 6.0;
            if !third.is_finite() || !cross.is_finite() {
                continue;
            }
            for &i in t {
                // The cross product's length is twice the face area: an area-weighted normal.
                self.acc_nrm[i as usize] += cross;
                self.acc_area[i as usize] += third;
            }
        }
        for (n, a) in self.acc_nrm.iter_mut().zip(self.acc_area.iter_mut()) {
            match n.try_normalize() {
                Some(u) => *n = u,
                None => {
                    *n = Vec3::ZERO;
                    *a = 0.0; // a fold with no net direction casts and receives nothing
                }
            }
        }
    }

    fn gather_elements(&mut self, positions: &[Vec3]) {
        for (k, &v) in self.order.iter().enumerate() {
            let v = v as usize;
            self.pos[k] = positions[v];
            self.nrm[k] = self.acc_nrm[v];
            self.area[k] = self.acc_area[v];
        }
    }

    /// Median split of `order[first..first + len]` on the longest axis; returns the node index.
    fn build(&mut self, positions: &[Vec3], order: &mut [u32], first: usize, len: usize) -> u32 {
        let index = self.nodes.len() as u32;
        self.nodes.push(TreeNode {
            first: first as u32,
            count: len as u32,
            left: NONE,
            right: NONE,
            ..Default::default()
        });
        if len <= LEAF_SIZE {
            return index;
        }
        let slice = &mut order[first..first + len];
        let (lo, hi) = slice
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &e| {
                let p = positions[e as usize];
                (lo.min(p), hi.max(p))
            });
        let axis = (hi - lo).max_position();
        let mid = len / 2;
        slice.select_nth_unstable_by(mid, |&a, &b| {
            positions[a as usize][axis].total_cmp(&positions[b as usize][axis])
        });
        let left = self.build(positions, order, first, mid);
        let right = self.build(positions, order, first + mid, len - mid);
        self.nodes[index as usize].left = left;
        self.nodes[index as usize].right = right;
        index
    }

    /// Recomputes every node's disc (area, centroid, normal, radius) from the elements.
    fn refit(&mut self) {
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            let range = node.first as usize..(node.first + node.count) as usize;
            // Relative to the first element: far from the origin the weighted sum of absolute
            // positions rounds off the plane its elements share (a flat ground at y = 1e6 got a
            // parent disc slightly above it, and its vertices shadows of 5e-7).
            let origin = self.pos.get(range.start).copied().unwrap_or(Vec3::ZERO);
            let (mut area, mut offset, mut normal) = (0.0f32, Vec3::ZERO, Vec3::ZERO);
            for e in range.clone() {
                let a = self.area[e];
                area += a;
                offset += (self.pos[e] - origin) * a;
                normal += self.nrm[e] * a;
            }
            let centroid = if area > 0.0 {
                origin + offset / area
            } else {
                origin
            };
            let radius = self.pos[range]
                .iter()
                .map(|p| p.distance(centroid))
                .fold(0.0f32, f32::max);
            let n = &mut self.nodes[i];
            n.area = area;
            n.pos = centroid;
            n.nrm = normal.normalize_or_zero();
            n.radius = radius;
        }
    }

    /// Each node's area-weighted mean of the previous pass's accessibility.
    fn aggregate_access(&mut self) {
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            let acc = if node.left == NONE {
                let (mut s, mut a) = (0.0f32, 0.0f32);
                for e in node.first as usize..(node.first + node.count) as usize {
                    s += self.area[e] * self.prev[e];
                    a += self.area[e];
                }
                if a > 0.0 {
                    s / a
                } else {
                    1.0
                }
            } else {
                let (l, r) = (
                    self.nodes[node.left as usize],
                    self.nodes[node.right as usize],
                );
                let a = l.area + r.area;
                if a > 0.0 {
                    (l.area * l.access + r.area * r.access) / a
                } else {
                    1.0
                }
            };
            self.nodes[i].access = acc;
        }
    }

    /// Calls `emit(position, normal, area, source)` for every emitter that element `r` sees at
    /// the hierarchy's level of detail: single elements (`Source::Element`) or parents used as
    /// one disc (`Source::Node`). The receiver itself is skipped.
    #[inline]
    fn visit(&self, r: usize, mut emit: impl FnMut(Vec3, Vec3, f32, Source)) {
        let s = &self.settings;
        let pr = self.pos[r];
        let bounded = s.max_distance.is_finite();
        if s.brute {
            for e in 0..self.pos.len() {
                if e != r && (!bounded || self.pos[e].distance(pr) <= s.max_distance) {
                    emit(self.pos[e], self.nrm[e], self.area[e], Source::Element(e));
                }
            }
            return;
        }
        let rank = r as u32;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let index = stack[sp] as usize;
            let node = &self.nodes[index];
            let d2 = node.pos.distance_squared(pr);
            if bounded && d2.sqrt() - node.radius > s.max_distance {
                continue;
            }
            let contains = rank >= node.first && rank < node.first + node.count;
            // A parent straddling max_distance is opened rather than used whole: its elements
            // beyond the bound must not count.
            let within = !bounded || d2.sqrt() + node.radius <= s.max_distance;
            if !contains
                && within
                && node.left != NONE
                && d2 >= s.threshold * (node.area / PI).max(node.radius * node.radius)
            {
                emit(node.pos, node.nrm, node.area, Source::Node(index));
            } else if node.left == NONE {
                for e in node.first as usize..(node.first + node.count) as usize {
                    if e != r && (!bounded || self.pos[e].distance(pr) <= s.max_distance) {
                        emit(self.pos[e], self.nrm[e], self.area[e], Source::Element(e));
                    }
                }
            } else {
                // Median splits keep the tree balanced, depth ≤ log2(elements) + 1 (29 for the
                // largest mesh aokit accepts), and a depth-first stack holds at most depth + 1
                // entries: 64 cannot fill. (Indexing would panic rather than drop children.)
                stack[sp] = node.left;
                stack[sp + 1] = node.right;
                sp += 2;
            }
        }
    }

    /// Shadow sum and bent-normal sum at element `r`, with emitters weighted by `self.prev`.
    fn gather(&self, r: usize) -> (f32, Vec3) {
        let (pr, nr, form) = (self.pos[r], self.nrm[r], self.settings.form);
        let (mut sum, mut dir) = (0.0f32, Vec3::ZERO);
        self.visit(r, |pe, ne, ae, source| {
            let access = match source {
                Source::Element(e) => self.prev[e],
                Source::Node(i) => self.nodes[i].access,
            };
            let (sh, v) = shadow(form, pr, nr, pe, ne, ae);
            sum += sh * access;
            dir += v * (sh * access);
        });
        (sum, dir)
    }

    /// Diffuse interreflection between the elements (§3.1.4): from outgoing radiance `direct`
    /// (per vertex, RGB) and `albedo` (per vertex, RGB), `bounces` transfers
    /// `L⁽ᵏ⁺¹⁾_R = ρ_R · Σ_E F(R→E) · L⁽ᵏ⁾_E`, where `F` is the point-to-disc form factor
    /// `A·cosθ_E·cosθ_R/(πr² + A)` over the front faces that see each other, and parents carry
    /// the area-weighted mean radiance of their elements. Returns per vertex
    /// `L⁽⁰⁾ + … + L⁽ᵇᵒᵘⁿᶜᵉˢ⁾` (vertices without an element keep `direct`). Like Bunnell's, the
    /// transfer ignores occlusion between emitter and receiver.
    pub fn indirect(&self, albedo: &[Vec3], direct: &[Vec3], bounces: u32) -> Vec<Vec3> {
        assert_eq!(albedo.len(), self.vertex_count, "one albedo per vertex");
        assert_eq!(direct.len(), self.vertex_count, "one radiance per vertex");
        let m = self.order.len();
        let rho: Vec<Vec3> = self.order.iter().map(|&v| albedo[v as usize]).collect();
        let mut level: Vec<Vec3> = self.order.iter().map(|&v| direct[v as usize]).collect();
        let mut total = level.clone();
        let mut node_light = vec![Vec3::ZERO; self.nodes.len()];
        for _ in 0..bounces {
            for i in (0..self.nodes.len()).rev() {
                let node = self.nodes[i];
                node_light[i] = if node.left == NONE {
                    let range = node.first as usize..(node.first + node.count) as usize;
                    let (mut s, mut a) = (Vec3::ZERO, 0.0f32);
                    for (l, &ar) in level[range.clone()].iter().zip(&self.area[range]) {
                        s += *l * ar;
                        a += ar;
                    }
                    if a > 0.0 {
                        s / a
                    } else {
                        Vec3::ZERO
                    }
                } else {
                    let (l, r) = (
                        &self.nodes[node.left as usize],
                        &self.nodes[node.right as usize],
                    );
                    let a = l.area + r.area;
                    if a > 0.0 {
                        (node_light[node.left as usize] * l.area
                            + node_light[node.right as usize] * r.area)
                            / a
                    } else {
                        Vec3::ZERO
                    }
                };
            }
            let next: Vec<Vec3> = (0..m)
                .into_par_iter()
                .with_min_len(256)
                .map(|r| {
                    let (pr, nr) = (self.pos[r], self.nrm[r]);
                    let mut gathered = Vec3::ZERO;
                    self.visit(r, |pe, ne, ae, source| {
                        let (f, _) = shadow(ShadowForm::FrontFace, pr, nr, pe, ne, ae);
                        let light = match source {
                            Source::Element(e) => level[e],
                            Source::Node(i) => node_light[i],
                        };
                        gathered += light * f;
                    });
                    rho[r] * gathered
                })
                .collect();
            for (t, n) in total.iter_mut().zip(&next) {
                *t += *n;
            }
            level = next;
        }
        let mut out = direct.to_vec();
        for (k, &v) in self.order.iter().enumerate() {
            out[v as usize] = total[k];
        }
        out
    }

    /// Runs the passes and the combination; results in [`DiscSolver::visibility`] and
    /// [`DiscSolver::bent_normals`]. Allocates nothing.
    pub fn solve(&mut self) {
        let passes = self.settings.passes.max(1);
        self.prev.iter_mut().for_each(|a| *a = 1.0);
        self.older.iter_mut().for_each(|a| *a = 1.0);
        for _ in 0..passes {
            self.aggregate_access();
            let mut next = std::mem::take(&mut self.next);
            let mut bent = std::mem::take(&mut self.bent);
            let this = &*self;
            next.par_iter_mut()
                .zip(bent.par_iter_mut())
                .enumerate()
                .with_min_len(256)
                .for_each(|(r, (out, b))| {
                    let (sum, dir) = this.gather(r);
                    let step = (1.0 - sum).clamp(0.0, 1.0);
                    *out = match this.settings.combine {
                        Combine::Damped => 0.5 * this.prev[r] + 0.5 * step,
                        _ => step,
                    };
                    *b = (this.nrm[r] - dir).normalize_or_zero();
                });
            self.next = next;
            self.bent = bent;
            // Rotate: older ← prev ← next (this pass); next is free for the following pass.
            std::mem::swap(&mut self.older, &mut self.prev);
            std::mem::swap(&mut self.prev, &mut self.next);
        }
        let average = self.settings.combine == Combine::Average && passes >= 2;
        for (k, &v) in self.order.iter().enumerate() {
            let a = if average {
                0.5 * (self.prev[k] + self.older[k])
            } else {
                self.prev[k]
            };
            self.out_visibility[v as usize] = a;
            self.out_bent[v as usize] = self.bent[k];
        }
    }

    /// Visibility per vertex after [`DiscSolver::solve`] (1 where a vertex has no element).
    pub fn visibility(&self) -> &[f32] {
        &self.out_visibility
    }

    /// Bent normal per vertex after [`DiscSolver::solve`] (zero where a vertex has no element).
    pub fn bent_normals(&self) -> &[Vec3] {
        &self.out_bent
    }

    pub fn memory_bytes(&self) -> usize {
        self.pos.len() * (12 * 3 + 4 * 5)
            + self.vertex_count * (12 * 2 + 4 * 3)
            + self.nodes.len() * std::mem::size_of::<TreeNode>()
            + self.triangles.len() * 12
    }

    /// Area of vertex `v`'s element (0 if it has none).
    pub fn element_area(&self, v: usize) -> f32 {
        match self.rank[v] {
            NONE => 0.0,
            k => self.area[k as usize],
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }
}

/// The disc method behind the registry.
pub struct DiscAo {
    pub settings: DiscSettings,
}

impl DiscAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(DiscAo {
            settings: DiscSettings::from_params(p)?,
        })
    }
}

impl AoMethod for DiscAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        let mesh = scene.world();
        Ok(Box::new(DiscSolver::new(
            &mesh.positions,
            &mesh.triangles,
            self.settings,
        )))
    }
}

/// The solver is the prepared state: each evaluation solves in place (every pass starts from
/// open elements, [`DiscSolver::solve`]).
impl PreparedAo for DiscSolver {
    fn memory_bytes(&self) -> usize {
        DiscSolver::memory_bytes(self)
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        let mesh = scene.world();
        *self = DiscSolver::new(&mesh.positions, &mesh.triangles, self.settings);
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        if !matches!(receivers, Receivers::Vertices) {
            return Err(Error::parameter(
                "discs: only vertex receivers (elements are the vertices)",
            ));
        }
        self.solve();
        progress(self.vertex_count() as u64);
        Ok(AoOutput {
            visibility: self.visibility().to_vec(),
            bent_normals: Some(self.bent_normals().to_vec()),
            ..AoOutput::default()
        })
    }
}
