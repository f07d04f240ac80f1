//! Hemispherical rasterization: per-vertex visibility masks built from plane look-up tables.
//!
//! This work is based on: J. Kautz, J. Lehtinen & T. Aila, "Hemispherical Rasterization for
//! Self-Shadowing of Dynamic Objects", EGSR 2004 (the report's §3.2).
//!
//! The mask (§3.2.2): `mask × mask` one-bit pixels over the unit disc in the receiver's tangent
//! frame, pixel (x, y) standing for the direction `(x, y, √(1 − x² − y²))`. That is the
//! orthographic projection of the hemisphere onto its base (the Nusselt analog), so every pixel
//! inside the disc carries the same cosine-weighted solid angle `π / N_disc` and
//! `visibility = 1 − popcount(occluded ∧ disc) / N_disc` (ERRATA §3.2, checked by a test against
//! the closed-form projected area of a triangle). Bits are packed row-major into `u64` words:
//! for the 32 × 32 default that is the paper's 32 `u32` rows, two to a word.
//!
//! Plane masks: each triangle edge and the receiver define a plane through the origin; a
//! direction sees the triangle iff it lies on the inner side of all three (the triangle's
//! cone), so a triangle's mask is the AND of three plane masks and the scene's the OR of its
//! triangles'. Plane masks come from a table over 3 cube faces × `plane_table²` quantized plane
//! normals (canonical sign: the dominant component positive; the opposite half-space is the
//! complement). Two triangles sharing an edge look up the same entry with opposite signs, so
//! along that edge their masks neither crack nor overlap, whatever the quantization; at a
//! shared vertex the quantized planes of different edges need not meet in one point, which can
//! claim a pixel twice (harmless under OR; tested on a fan of triangles).
//!
//! Tangent-plane clipping: the cone test with the table's disc pixels (all above the tangent
//! plane) is the exact clip — a triangle crossing the tangent plane covers precisely the
//! directions that hit its upper part (tested against per-pixel ray casts); triangles wholly
//! below are culled first. The receiver looks from a point lifted by a millionth of the scene's
//! diagonal along its normal (the reference's rays start just above the surface too), so its
//! own one-ring is rasterized like every other triangle: on flat and convex ground it lies below
//! the tangent plane and is culled, at a concave crease it blocks what lies behind its planes —
//! the inside edges and corners of a closed box are exactly 0, which skipping the one-ring (the
//! paper's receiver sits on the surface) left far too open (BENCHMARKS.md, section "Robustness:
//! origin offsets, degenerate input, the vertex-ring tests, hostile files, 2026-12-16"). Shared
//! edges look up the same plane masks from either side, so a closed surface's masks tile the
//! whole sphere.
//!
//! Far field (§3.2.3, 3): triangles of the full mesh that come within `near_radius` (a fraction
//! of the bounding-box diagonal) of the receiver, and triangles of a simplified mesh
//! (meshoptimizer's quadric simplifier, welded by position, `far_ratio` of the triangles) that
//! stay beyond `0.6 · near_radius`: masks are OR-ed, so the overlap band costs nothing in
//! accuracy and leaves no gap between the two. Distances are to the triangle's nearest point,
//! not its centroid: a large simplified triangle passing close by would otherwise darken a
//! receiver falsely (on the bunny it caused the largest errors; a one-off measurement). `near_radius=inf`
//! rasterizes the full mesh for every vertex — the paper's O(n_v · n_t). The radius is a share
//! of the whole scene's diagonal, so a scene much larger than its detailed parts wants a smaller
//! one: on the shipped contact scene (a 5 m ground under a 1 m bunny, t = 2 s) `near_radius=0.01`
//! is much faster than the default at the same mean visibility, both close to the reference's
//! (a one-off measurement, not kept in BENCHMARKS.md).
//!
//! Cost: the near radius and the far mesh are shares of the scene, so as a mesh is cut finer the
//! triangles within each receiver's reach grow with it: O(n_v · n_t) with a small factor, not
//! O(n_v log n_t) (on a character cut twice and three times, 42,788 and 167,584 vertices, 1.9 s
//! and 14.7 s: BENCHMARKS, "Hemispherical rasterization on detailed characters, culled through
//! trees"). The culling below cuts the factor, not the order.
//!
//! Culling: both meshes sit in trees of boxes (`TriangleTree`). A receiver skips each
//! subtree wholly below the elevation of the lowest pixel centres (between them and the
//! horizon no pixel samples: most of a smooth receiver's own neighbourhood lies there),
//! outside the distances it wants, or hidden (every pixel its bounding cone could reach is set
//! already; nearer subtrees go first), and each triangle that lies that low or holds no pixel
//! centre or only set ones, before its planes are computed. A skipped triangle's cone holds no
//! pixel centre that is not set already: the pixels lost are those its quantized plane mask
//! claimed beyond its cone, where the ray through the pixel's centre misses it (tested). Such
//! a pixel can lie in a neighbour's cone whose own quantized mask misses it (the table errs
//! both ways at edges, and nearly edge-on triangles claim pixels far off), and then reads open
//! where the exact cones would close it: 3 of 590k set pixels on the test scene's 64² masks.
//! On a 42,788-vertex character, 736 vertices read one to five pixels more open, and the RMSE
//! against the reference went from 0.01400 to 0.01399. That is what makes a detailed mesh
//! affordable: on that character a receiver meets 4.6k triangles near enough to rasterize,
//! and 93 of them set a pixel.
//!
//! Beyond AO (eq. 12): with `sh=full` the transfer vector in SH bands 0–2 is summed over the
//! visible pixels (through their moments, [`crate::sh::sum_from_moments`]); `sh=grey` uses the
//! 4 × 4 down-sampled grey mask of §3.2.3 (2) instead — per block, its visible fraction times
//! the block's moments. `environment=FILE` lights each vertex with an equirectangular map
//! projected to SH. The bent normal is the mean visible direction.
//!
//! Deviations: the 2004 method ran on the GPU per frame; here the masks are built on the CPU,
//! one receiver per task. Vertices without a normal (unused by any face) get 1.
//!
//! `max_distance` (eq. 1's bound, beyond the paper): triangles are clipped to the ball of that
//! radius around the receiver — split into four until each part lies wholly inside or outside,
//! down to a mask pixel's footprint at that distance — so a direction is blocked only by
//! surface within reach, as the reference's rays of that length see it.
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
//! let method = registry::create("hemiraster", &Params::parse_list("").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let v = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap().visibility;
//! let world = scene.world();
//! let at = |p: Vec3| (0..v.len()).min_by(|&i, &j| {
//!     world.positions[i].distance(p).total_cmp(&world.positions[j].distance(p))
//! }).unwrap();
//! let (under, corner) = (v[at(Vec3::new(0.25, 0.0, 0.0))], v[at(Vec3::new(2.0, 0.0, 2.0))]);
//! assert!(under + 0.2 < corner, "{under} under the ball, {corner} at the corner");
//! ```

use crate::environment::Environment;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling, SurveyRow,
};
use crate::scene::Scene;
use crate::sh::{self, Sh9};
use glam::{Mat3, Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

crate::settings! {
    /// Settings of hemispherical rasterization.
    #[derive(Debug, Clone, PartialEq)]
    pub struct HemiRasterSettings for "hemiraster" {
        mask: u32 = "32", "visibility-mask side in pixels: 16, 32 or 64", unit "pixels",
            valid "16, 32 or 64" if |v| matches!(v, 16 | 32 | 64);
        near_radius: f32 = "0.03", "far field: the full mesh within this fraction of the bounding-box diagonal, a simplified mesh beyond; inf = full mesh everywhere",
            unit "share of the diagonal", valid "positive (or inf)" if |v| *v > 0.0;
        far_ratio: f32 = "0.02", "share of the triangles kept in the simplified far-field mesh",
            valid "in (0, 1]" if |v| *v > 0.0 && *v <= 1.0, applies "a finite near_radius" if |s| s.near_radius.is_finite();
        far_error: f32 = "0.1", "the simplified mesh departs from the input by at most this share of the near radius",
            valid "a positive number" if |v| *v > 0.0 && v.is_finite(), applies "a finite near_radius" if |s| s.near_radius.is_finite();
        plane_table: u32 = "65", "plane look-up table: quantized plane normals per axis on each of 3 cube faces (odd, so the tangent plane itself is exact)",
            valid "odd and in 9..=513" if |v| (9..=513).contains(v) && v % 2 == 1;
        sh: ShMode = "none", "transfer vector of eq. 12 in SH bands 0-2: none, full (every pixel) or grey (4x4 grey mask)";
        environment: Option<PathBuf> = "", "equirectangular map (PNG, JPEG or HDR) to light the vertices with through the SH transfer";
        max_distance: f32 = "inf", "the parts of triangles farther than this from the receiver are clipped away (scene units; inf = eq. 1)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "hemiraster",
    title: "Hemispherical rasterization of per-vertex visibility masks (Kautz et al.)",
    paper: "Kautz, Lehtinen & Aila 2004, EGSR (report §3.2)",
    receivers: &[ReceiverKind::Vertices, ReceiverKind::Points],
    params: HemiRasterSettings::PARAMS,
    presets: &[
        Preset {
            name: "m16",
            params: "mask=16",
            compare: true,
        },
        Preset {
            name: "m32",
            params: "mask=32",
            compare: true,
        },
        Preset {
            name: "m64",
            params: "mask=64",
            compare: true,
        },
        Preset {
            name: "m16-full",
            params: "mask=16,near_radius=inf",
            compare: false,
        },
        Preset {
            name: "m32-full",
            params: "mask=32,near_radius=inf",
            compare: false,
        },
        Preset {
            name: "m64-full",
            params: "mask=64,near_radius=inf",
            compare: false,
        },
    ],
    inter_object: false,
    survey: Some(SurveyRow {
        section: "3.2",
        family: "vertex",
        p: "≪",
        i: "-",
        s: "+",
        d: "+",
    }),
    complexity: "O(n_v n_t)",
    scaling: Scaling::Vertices,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.012),
        points: Some(0.012),
        pixels: None,
        limits: &[],
    },
};

/// `Vec2::floor` for the mask's pixel range (|x| < 2²²), without the calls to libm that the
/// baseline x86-64 target (no SSE4.1 rounding) makes for it, nor the range checks of a
/// float-to-integer cast: adding and taking away 1.5 · 2²³ rounds to the nearest integer,
/// one less where that rounded up. These were a fifth of the method's time on a
/// 42,788-vertex character.
#[inline(always)]
fn floor(v: Vec2) -> Vec2 {
    const MAGIC: f32 = 12_582_912.0;
    let f = |x: f32| {
        let r = (x + MAGIC) - MAGIC;
        if r > x {
            r - 1.0
        } else {
            r
        }
    };
    Vec2::new(f(v.x), f(v.y))
}

#[inline(always)]
fn ceil(v: Vec2) -> Vec2 {
    -floor(-v)
}

/// The pixels (columns and rows from `lo` to `hi`) a triangle can set, and whether it is
/// rasterized per pixel ([`SMALL_PIXELS`]) or through the plane table.
#[derive(Clone, Copy, Default)]
struct Footprint {
    lo: Vec2,
    hi: Vec2,
    small: bool,
}

/// Triangles spanning at most this many mask pixels are rasterized exactly, per pixel.
const SMALL_PIXELS: f32 = 9.0;

/// Where the far-field triangles start, as a share of the near radius (the overlap band).
const FAR_START: f32 = 0.6;

crate::choices! {
    /// Which transfer vector (eq. 12) is computed.
    pub enum ShMode {
        None = "none",
        /// From every mask pixel.
        Full = "full",
        /// From a 4×4 grey mask.
        Grey = "grey",
    }
}

/// The hemispherical-rasterization method.
#[derive(Clone)]
pub struct HemiRasterAo {
    pub settings: HemiRasterSettings,
    /// The environment map's SH projection, read when the method is created (so a missing
    /// file is refused before any work).
    lighting: Option<[Vec3; sh::COEFFICIENTS]>,
}

/// Hemispherical rasterization prepared for a scene.
pub struct PreparedHemiRaster {
    method: HemiRasterAo,
    prep: Prepared,
}

struct Prepared {
    mesh: Arc<Mesh>,
    /// The scene's BVH (shared with the reference): the receivers' offsets and contacts.
    bvh: Arc<crate::raytrace::Bvh>,
    /// The full mesh's triangles in a tree of boxes; with the far field on, a receiver
    /// rasterizes those that come within `radius` of it.
    near: TriangleTree,
    full: Bounds,
    /// Infinite when the far field is off (every triangle is near).
    radius: f32,
    /// One over the scene's diagonal: tangent-space coordinates are scaled by it, so that the
    /// mask tests' products (up to the sixth power of a coordinate) neither underflow on
    /// micrometre scenes nor overflow on large ones — the tests are scale-invariant.
    unit: f32,
    far: FarMesh,
    tables: TablesAny,
}

/// Per triangle its centroid and the distance from it to the farthest vertex.
#[derive(Default)]
struct Bounds {
    centroids: Vec<Vec3>,
    extents: Vec<f32>,
}

impl Bounds {
    fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bounds {
        let centroids: Vec<Vec3> = triangles
            .iter()
            .map(|t| t.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0)
            .collect();
        let extents = triangles
            .iter()
            .zip(&centroids)
            .map(|(t, c)| {
                t.iter()
                    .map(|&i| positions[i as usize].distance(*c))
                    .fold(0.0, f32::max)
            })
            .collect();
        Bounds { centroids, extents }
    }

    fn memory_bytes(&self) -> usize {
        self.centroids.len() * std::mem::size_of::<Vec3>() + self.extents.len() * 4
    }
}

/// The simplified mesh, with its triangle bounds.
#[derive(Default)]
struct FarMesh {
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    bounds: Bounds,
    tree: TriangleTree,
}

impl Bounds {
    /// Whether triangle `t` (vertices `v`) comes nearer to `p` than `r`: the centroid or the
    /// bounding sphere settles most cases, the exact distance the rest.
    #[inline]
    fn nearer_than(&self, t: usize, v: [Vec3; 3], p: Vec3, r: f32) -> bool {
        let dc = self.centroids[t].distance(p);
        if dc < r {
            return true;
        }
        if dc - self.extents[t] >= r {
            return false;
        }
        triangle_distance(p, v) < r
    }
}

/// Distance from `p` to the triangle `t` (Ericson, Real-Time Collision Detection, §5.1.5).
fn triangle_distance(p: Vec3, [a, b, c]: [Vec3; 3]) -> f32 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (p - (a + ab * (d1 / (d1 - d3)))).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (p - (a + ac * (d2 / (d2 - d6)))).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).length()
}

enum TablesAny {
    M16(Box<Tables<4>>),
    M32(Box<Tables<16>>),
    M64(Box<Tables<64>>),
}

impl HemiRasterAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        let mut settings = HemiRasterSettings::from_params(p)?;
        let lighting = match &settings.environment {
            None => None,
            Some(path) => {
                // Lighting goes through the transfer vector, so it needs one.
                if settings.sh == ShMode::None {
                    settings.sh = ShMode::Full;
                }
                Some(Environment::load(path)?.sh_projection())
            }
        };
        Ok(HemiRasterAo { settings, lighting })
    }
}

/// Mask look-up tables for masks of `W` 64-bit words.
struct Tables<const W: usize> {
    /// Mask side in pixels.
    side: usize,
    /// Quantized plane normals per axis on each cube face.
    table: usize,
    /// `3 · table²` plane masks: pixels `d` with `m·d ≥ 0`.
    planes: Vec<[u64; W]>,
    disc: [u64; W],
    disc_count: u32,
    /// Tangent-space direction per pixel (zero outside the disc).
    dirs: Vec<Vec3>,
    /// Disc pixels of each 4 × 4 block, with their moments.
    blocks: Vec<([u64; W], Moments)>,
    /// The sine and cosine of the largest angle by which a plane's table entry departs from
    /// the plane: its normal's two minor coordinates, over the major one, are rounded to a
    /// step of `2 / (table − 1)`, which turns it by at most `√2 / (table − 1)` radians.
    widen: (f32, f32),
    /// The sine of an elevation below every disc pixel's centre: that of the lowest, less
    /// [`Tables::widen`]'s angle. Below it lie only directions between the rim pixels'
    /// centres and the horizon, which no pixel samples (on a smooth surface, most of the
    /// receiver's own neighbourhood); a triangle there holds no pixel centre, whatever pixels
    /// its quantized planes would claim.
    lowest: f32,
}

/// Σ1, Σd and Σddᵀ over a set of directions.
#[derive(Clone, Copy)]
struct Moments {
    count: f32,
    first: Vec3,
    second: Mat3,
}

impl Moments {
    const ZERO: Moments = Moments {
        count: 0.0,
        first: Vec3::ZERO,
        second: Mat3::ZERO,
    };

    fn add(&mut self, d: Vec3, w: f32) {
        self.count += w;
        self.first += d * w;
        self.second += Mat3::from_cols(d * (d.x * w), d * (d.y * w), d * (d.z * w));
    }

    fn add_scaled(&mut self, m: &Moments, w: f32) {
        self.count += m.count * w;
        self.first += m.first * w;
        self.second += m.second * w;
    }
}

impl<const W: usize> Tables<W> {
    fn new(table: usize) -> Box<Self> {
        let side = ((W * 64) as f64).sqrt() as usize;
        debug_assert_eq!(side * side, W * 64);
        let mut dirs = vec![Vec3::ZERO; side * side];
        let mut disc = [0u64; W];
        for r in 0..side {
            for c in 0..side {
                let x = (c as f32 + 0.5) / side as f32 * 2.0 - 1.0;
                let y = (r as f32 + 0.5) / side as f32 * 2.0 - 1.0;
                let rr = x * x + y * y;
                if rr < 1.0 {
                    let bit = r * side + c;
                    dirs[bit] = Vec3::new(x, y, (1.0 - rr).sqrt());
                    disc[bit / 64] |= 1 << (bit % 64);
                }
            }
        }
        let half = (table - 1) as f32 * 0.5;
        let mut planes = Vec::with_capacity(3 * table * table);
        for k in 0..3 {
            for iu in 0..table {
                for iv in 0..table {
                    let mut m = Vec3::ZERO;
                    m[k] = 1.0;
                    m[(k + 1) % 3] = iu as f32 / half - 1.0;
                    m[(k + 2) % 3] = iv as f32 / half - 1.0;
                    let mut mask = [0u64; W];
                    for (bit, d) in dirs.iter().enumerate() {
                        if *d != Vec3::ZERO && m.dot(*d) >= 0.0 {
                            mask[bit / 64] |= 1 << (bit % 64);
                        }
                    }
                    planes.push(mask);
                }
            }
        }
        let block = side / 4;
        let mut blocks = vec![([0u64; W], Moments::ZERO); 16];
        for (bit, d) in dirs.iter().enumerate() {
            if *d == Vec3::ZERO {
                continue;
            }
            let (r, c) = (bit / side, bit % side);
            let b = &mut blocks[(r / block) * 4 + c / block];
            b.0[bit / 64] |= 1 << (bit % 64);
            b.1.add(*d, 1.0);
        }
        let disc_count = disc.iter().map(|w| w.count_ones()).sum();
        let turn = std::f32::consts::SQRT_2 / (table - 1) as f32;
        let rim = dirs
            .iter()
            .filter(|d| **d != Vec3::ZERO)
            .map(|d| d.z)
            .fold(1.0f32, f32::min);
        Box::new(Tables {
            lowest: (rim.asin() - turn).max(0.0).sin(),
            widen: (turn.sin(), turn.cos()),
            side,
            table,
            planes,
            disc,
            disc_count,
            dirs,
            blocks,
        })
    }

    /// The mask of `{d : m·d ≥ 0}` from the table, as (entry, complement?).
    #[inline(always)]
    fn plane(&self, m: Vec3) -> (&[u64; W], u64) {
        let a = m.abs();
        let (k, mk, u, v) = if a.x >= a.y && a.x >= a.z {
            (0, m.x, m.y, m.z)
        } else if a.y >= a.z {
            (1, m.y, m.z, m.x)
        } else {
            (2, m.z, m.x, m.y)
        };
        // u/mk is the same for m and −m: both look up one entry, with opposite complements.
        let half = (self.table - 1) as f32 * 0.5;
        let index =
            |t: f32| (((t / mk) + 1.0) * half + 0.5).clamp(0.0, (self.table - 1) as f32) as usize;
        let entry = (k * self.table + index(u)) * self.table + index(v);
        let flip = if mk < 0.0 { !0u64 } else { 0 };
        (&self.planes[entry], flip)
    }

    /// ORs the mask of triangle (`a`, `b`, `c`), in tangent space relative to the receiver,
    /// into `acc`.
    ///
    /// A triangle whose projection spans at most [`SMALL_PIXELS`] pixels is tested exactly at
    /// those pixel centres instead of through the table: the union of many tiny triangles'
    /// quantized masks grows outwards at silhouettes (the union of jittered shapes), a dark
    /// bias the exact test does not have. Its pixels are bounded first ([`Tables::centres`]):
    /// on a detailed mesh most triangles hold no pixel centre, or only ones already set, and
    /// are done with before their planes are computed (nine in ten of those a receiver of a
    /// 42,788-vertex character rasterizes). A tree leaf's triangles take the same steps
    /// through [`Tables::may_set`] and [`Tables::rasterize_within`], with their corners moved
    /// to tangent space once per vertex.
    #[inline(always)]
    fn rasterize(&self, a: Vec3, b: Vec3, c: Vec3, acc: &mut [u64; W]) {
        let (wanted, footprint) = self.classify([a, b, c].map(|v| (v, self.corner(v))));
        if wanted {
            self.rasterize_within(a, b, c, footprint, acc);
        }
    }

    /// [`Tables::rasterize`] of a triangle that [`Tables::classify`] wants, with its
    /// [`Footprint`].
    #[inline(always)]
    fn rasterize_within(&self, a: Vec3, b: Vec3, c: Vec3, f: Footprint, acc: &mut [u64; W]) {
        let Footprint { lo, hi, small } = f;
        if small && self.all_set(acc, lo, hi) {
            return;
        }
        let (ab, bc, ca) = (a.cross(b), b.cross(c), c.cross(a));
        let det = a.dot(bc);
        // The receiver lies in the triangle's plane (or at one of its vertices: its one-ring).
        if det * det <= 1e-12 * a.length_squared() * b.length_squared() * c.length_squared() {
            return;
        }
        let s = if det < 0.0 { -1.0 } else { 1.0 };
        let (m1, m2, m3) = (bc * s, ca * s, ab * s);
        if small {
            for r in lo.y as usize..=hi.y as usize {
                for col in lo.x as usize..=hi.x as usize {
                    let bit = r * self.side + col;
                    if acc[bit / 64] & (1 << (bit % 64)) != 0 {
                        continue;
                    }
                    let d = self.dirs[bit];
                    if d != Vec3::ZERO && m1.dot(d) >= 0.0 && m2.dot(d) >= 0.0 && m3.dot(d) >= 0.0 {
                        acc[bit / 64] |= 1 << (bit % 64);
                    }
                }
            }
            return;
        }
        let (p1, f1) = self.plane(m1);
        let (p2, f2) = self.plane(m2);
        let (p3, f3) = self.plane(m3);
        for w in 0..W {
            acc[w] |= (p1[w] ^ f1) & (p2[w] ^ f2) & (p3[w] ^ f3) & self.disc[w];
        }
    }

    /// A bit per triangle of a leaf (given by its `corners` in `moved`, the leaf's vertices
    /// in tangent space with their [`Tables::corner`]s) that [`Tables::rasterize`] might
    /// set a pixel for: neither wholly below the tangent plane nor below the lowest pixel
    /// centres ([`Tables::lowest`]), and either larger than [`SMALL_PIXELS`] or holding a
    /// pixel centre by [`Tables::centres`] ([`Tables::classify`]). The tests run over the
    /// whole leaf without branches and the survivors are rasterized after: about 11 ns a
    /// triangle on a 42,788-vertex character (Zen 5), where three in four fail them.
    #[inline(always)]
    fn may_set(
        &self,
        corners: &[[u8; 3]],
        moved: &[(Vec3, (Vec3, Vec2))],
    ) -> (u64, [Footprint; LEAF_TRIANGLES]) {
        let mut bits = 0u64;
        let mut footprints = [Footprint::default(); LEAF_TRIANGLES];
        for (i, k) in corners.iter().enumerate() {
            let (wanted, footprint) = self.classify(k.map(|k| moved[k as usize]));
            bits |= (wanted as u64) << i;
            footprints[i] = footprint;
        }
        (bits, footprints)
    }

    /// Whether a triangle with these corners (tangent space, with their [`Tables::corner`]s)
    /// might set a pixel, and its [`Footprint`] where it might; the tests of
    /// [`Tables::may_set`].
    #[inline(always)]
    fn classify(&self, corners: [(Vec3, (Vec3, Vec2)); 3]) -> (bool, Footprint) {
        let side = self.side as f32;
        let [(a, (ua, qa)), (b, (ub, qb)), (c, (uc, qc))] = corners;
        let above = a.z > 0.0 || b.z > 0.0 || c.z > 0.0;
        // Normalizing raises a coordinate by at most `grow`, as in `centres`.
        let high = ua.z.max(ub.z).max(uc.z);
        let lo = ceil(qa.min(qb).min(qc) - 0.5).max(Vec2::ZERO);
        let hi = floor(qa.max(qb).max(qc) + 0.5).min(Vec2::splat(side - 1.0));
        let span = (hi - lo + 1.0).max(Vec2::ZERO);
        let (bounded, grow, first, last) = self.centres([ua, ub, uc]);
        // Only a cone its corners bound is small: the corners of a large triangle nearly edge-on
        // through the receiver (another part's surface at a contact) can fall on a few pixels
        // while its cone covers half the disc, so per-pixel tests in their box missed it.
        let small = bounded & (span.x * span.y <= SMALL_PIXELS);
        let (first, last) = (first.max(lo), last.min(hi));
        let holds = (first.x <= last.x) & (first.y <= last.y);
        let square = (lo.x <= hi.x) & (lo.y <= hi.y);
        let seen = !bounded | (high * grow > self.lowest);
        let wanted = above & square & seen & (!small | holds);
        let footprint = Footprint {
            lo: if small { first } else { lo },
            hi: if small { last } else { hi },
            small,
        };
        (wanted, footprint)
    }

    /// Direction `v` (any length) as a unit vector, and where it falls on the mask in pixels:
    /// pixel (col, row) is centred at (col, row).
    #[inline(always)]
    fn corner(&self, v: Vec3) -> (Vec3, Vec2) {
        let u = v * (1.0 / v.length());
        (u, self.pixel(Vec2::new(u.x, u.y)))
    }

    /// Disc coordinates (−1 to 1) in pixels: pixel (col, row) is centred at (col, row).
    #[inline(always)]
    fn pixel(&self, x: Vec2) -> Vec2 {
        (x + 1.0) * (0.5 * self.side as f32) - 0.5
    }

    /// The pixels (first and last column and row) whose centres can lie in the cone over the
    /// unit vectors `u`, and the factor `grow` by which normalizing can raise a coordinate;
    /// valid where the first value is true (the corners less than 90° apart). Each direction
    /// of the cone is `q / |q|` for a point `q` of the flat triangle on the corners, whose
    /// coordinates lie in the corners' ranges; `|q|² = Σ αᵢαⱼ uᵢ·uⱼ` is at least the least of
    /// the corners' dot products, so normalizing moves a coordinate away from 0 by at most
    /// the factor `1 / √min uᵢ·uⱼ` (a hundredth of a pixel for a triangle a pixel wide).
    /// Unlike the vertices' pixel box widened by half a pixel, this holds every centre the
    /// cone holds however the edges bow. Without branches, for [`Tables::classify`].
    #[inline(always)]
    fn centres(&self, [a, b, c]: [Vec3; 3]) -> (bool, f32, Vec2, Vec2) {
        let least = a.dot(b).min(b.dot(c)).min(c.dot(a));
        let grow = 1.0 / least.max(f32::MIN_POSITIVE).sqrt();
        let (a, b, c) = (
            Vec2::new(a.x, a.y),
            Vec2::new(b.x, b.y),
            Vec2::new(c.x, c.y),
        );
        let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
        let (lo, hi) = (lo.min(lo * grow), hi.max(hi * grow));
        // A thousandth of a pixel more for the rounding of the corners and the pixel tests.
        (
            least > 0.0,
            grow,
            ceil(self.pixel(lo) - 1e-3),
            floor(self.pixel(hi) + 1e-3),
        )
    }

    /// Whether every disc pixel in the columns and rows from `lo` to `hi` (within the mask)
    /// is set in `acc`.
    #[inline(always)]
    fn all_set(&self, acc: &[u64; W], lo: Vec2, hi: Vec2) -> bool {
        let (c0, count) = (lo.x as usize, (hi.x - lo.x) as usize + 1);
        (lo.y as usize..=hi.y as usize).all(|r| {
            let bit = r * self.side + c0;
            let mask = if count == 64 {
                !0
            } else {
                ((1u64 << count) - 1) << (bit % 64)
            };
            (acc[bit / 64] | !self.disc[bit / 64]) & mask == mask
        })
    }

    /// Whether `acc` already holds every disc pixel whose centre a triangle within the box
    /// from `lo` to `hi` (tangent space, the receiver at the origin) could hold, so that the
    /// triangles there may be skipped. The box is bounded by a sphere, the sphere's directions
    /// by a cone, widened by the plane table's quantization ([`Tables::plane`] turns a plane
    /// by at most that angle: most pixels a triangle's planes claim beyond its cone lie within
    /// it, but not all — the intersection of nearly coplanar planes moves further), and the
    /// cone by the square of its `x` and `y` ranges.
    #[inline(always)]
    fn covered(&self, acc: &[u64; W], lo: Vec3, hi: Vec3) -> bool {
        let centre = (lo + hi) * 0.5;
        let reach = (hi - lo).length() * (0.5 * (1.0 + 1e-5)) + 1e-6;
        let distance = centre.length();
        if distance <= reach {
            return false;
        }
        let sin = reach / distance;
        let cos = (1.0 - sin * sin).sqrt();
        let (sin, cos) = (
            sin * self.widen.1 + cos * self.widen.0,
            cos * self.widen.1 - sin * self.widen.0,
        );
        if cos <= 0.0 {
            return false;
        }
        let axis = centre / distance;
        // The cosines with a tangent axis of the directions in the cone, from the axis's.
        let range = |u: f32| {
            let across = (1.0 - u * u).max(0.0).sqrt();
            let hi = if u >= cos {
                1.0
            } else {
                u * cos + across * sin
            };
            let lo = if -u >= cos {
                -1.0
            } else {
                u * cos - across * sin
            };
            (lo, hi)
        };
        let ((x0, x1), (y0, y1)) = (range(axis.x), range(axis.y));
        let first = ceil(self.pixel(Vec2::new(x0, y0))).max(Vec2::ZERO);
        let last = floor(self.pixel(Vec2::new(x1, y1))).min(Vec2::splat(self.side as f32 - 1.0));
        if first.x > last.x || first.y > last.y {
            return true;
        }
        self.all_set(acc, first, last)
    }

    /// The visible-pixel moments of `visible`, exactly or through the 4 × 4 grey mask.
    fn moments(&self, visible: &[u64; W], grey: bool) -> Moments {
        let mut m = Moments::ZERO;
        if grey {
            for (block, bm) in &self.blocks {
                let seen: u32 = (0..W).map(|w| (visible[w] & block[w]).count_ones()).sum();
                if bm.count > 0.0 {
                    m.add_scaled(bm, seen as f32 / bm.count);
                }
            }
        } else {
            for (w, &word) in visible.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let bit = w * 64 + bits.trailing_zeros() as usize;
                    m.add(self.dirs[bit], 1.0);
                    bits &= bits - 1;
                }
            }
        }
        m
    }

    /// The first moment (Σd) of the visible pixels.
    fn first_moment(&self, visible: &[u64; W]) -> Vec3 {
        let mut s = Vec3::ZERO;
        for (w, &word) in visible.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                s += self.dirs[w * 64 + bits.trailing_zeros() as usize];
                bits &= bits - 1;
            }
        }
        s
    }
}

/// Triangles in a tree of bounding boxes, split at the median centroid along the widest axis
/// down to leaves of at most [`LEAF_TRIANGLES`]. A receiver skips a subtree wholly below the
/// lowest pixel centres ([`Tables::lowest`]) or outside the distances it wants, and tests single triangles only in the
/// leaves its bounds cross; each leaf lists its vertices once, so a receiver moves a vertex to
/// tangent space once per leaf rather than once per triangle. Without it every receiver tested
/// every triangle of a uniform grid's cells around it: 10.9k on a 42,788-vertex character, of
/// which 4.6k came within reach and 1.6k above the tangent plane (BENCHMARKS, "Hemispherical
/// rasterization on a 42,788-vertex character").
#[derive(Default)]
struct TriangleTree {
    nodes: Vec<TreeNode>,
    /// Triangle ids, leaf by leaf.
    triangles: Vec<u32>,
    /// Per entry of `triangles`, its corners as indices into its leaf's vertex list.
    corners: Vec<[u8; 3]>,
    /// Vertex ids, leaf by leaf.
    vertices: Vec<u32>,
}

/// Leaf size of [`TriangleTree`]; its vertex list stays under 256 entries (`u8` corners).
const LEAF_TRIANGLES: usize = 16;

#[derive(Clone, Copy, Default)]
struct TreeNode {
    lo: Vec3,
    hi: Vec3,
    /// The largest extent ([`Bounds::extents`]) of a triangle beneath.
    max_extent: f32,
    /// An inner node: its second child (the first follows it). A leaf: its first entry of
    /// `triangles`.
    index: u32,
    /// A leaf: its first entry of `vertices`.
    first_vertex: u32,
    /// A leaf: its triangle count (0: an inner node) and its vertex count.
    triangle_count: u16,
    vertex_count: u16,
}

/// What a receiver wants of a subtree.
#[derive(Clone, Copy, PartialEq)]
enum Reach {
    /// Nothing beneath.
    Skip,
    /// Each triangle beneath, tested on its own.
    Test,
    /// Every triangle beneath, untested.
    All,
}

impl TreeNode {
    /// Whether every point of the box lies below the elevation whose sine is `lowest` as seen
    /// from `p` with normal `n` (`max over the box of (q − p)·n ≤ lowest · its distance from
    /// p`); with `lowest = 0`, on or below the tangent plane. Differences to `p` first, so
    /// that far from the origin the test keeps the precision of the tangent-space
    /// coordinates; its rounding is far below the receiver's lift, so no triangle beneath
    /// holds a pixel centre (as seen from the lifted receiver, whose elevations are lower).
    #[inline(always)]
    fn below(&self, p: Vec3, n: Vec3, lowest: f32, nearest: f32) -> bool {
        let (a, b) = ((self.lo - p) * n, (self.hi - p) * n);
        a.max(b).element_sum() <= lowest * nearest
    }

    /// The nearest and the farthest distance from `p` to the box.
    #[inline(always)]
    fn distances(&self, p: Vec3) -> (f32, f32) {
        let (a, b) = (self.lo - p, self.hi - p);
        let near = a.max(-b).max(Vec3::ZERO).length();
        let far = a.abs().max(b.abs()).length();
        (near, far)
    }
}

/// What a receiver wants of the triangles within and beyond a distance from it.
#[derive(Clone, Copy)]
struct Shell {
    radius: f32,
    /// For a subtree wholly within `radius` whose triangles' extents are at most
    /// `within_extent` (otherwise each is tested).
    within: Reach,
    within_extent: f32,
    /// For a subtree wholly beyond.
    beyond: Reach,
}

impl Shell {
    /// What a subtree `nearest` to `farthest` from the receiver is wanted for.
    #[inline(always)]
    fn settle(&self, node: &TreeNode, (nearest, farthest): (f32, f32)) -> Reach {
        if nearest >= self.radius * (1.0 + REACH_MARGIN) {
            self.beyond
        } else if farthest <= self.radius * (1.0 - REACH_MARGIN)
            && node.max_extent <= self.within_extent
        {
            self.within
        } else {
            Reach::Test
        }
    }
}

/// Box distances are compared with a relative margin so that a subtree is settled only where
/// each triangle's own test, with its own rounding, would settle it the same way.
const REACH_MARGIN: f32 = 1e-5;

impl TriangleTree {
    fn new(positions: &[Vec3], triangles: &[[u32; 3]], bounds: &Bounds) -> TriangleTree {
        let mut tree = TriangleTree::default();
        let mut ids: Vec<u32> = (0..triangles.len() as u32).collect();
        if !ids.is_empty() {
            tree.split(positions, triangles, bounds, &mut ids);
        }
        tree
    }

    fn split(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        bounds: &Bounds,
        ids: &mut [u32],
    ) {
        let at = self.nodes.len();
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        let mut max_extent = 0.0f32;
        for &t in ids.iter() {
            for &v in &triangles[t as usize] {
                lo = lo.min(positions[v as usize]);
                hi = hi.max(positions[v as usize]);
            }
            max_extent = max_extent.max(bounds.extents[t as usize]);
        }
        self.nodes.push(TreeNode {
            lo,
            hi,
            max_extent,
            ..TreeNode::default()
        });
        if ids.len() <= LEAF_TRIANGLES {
            let first_vertex = self.vertices.len();
            self.nodes[at].index = self.triangles.len() as u32;
            self.nodes[at].first_vertex = first_vertex as u32;
            self.nodes[at].triangle_count = ids.len() as u16;
            for &t in ids.iter() {
                let corners = triangles[t as usize].map(|v| {
                    let listed = &self.vertices[first_vertex..];
                    let k = listed.iter().position(|&w| w == v).unwrap_or(listed.len());
                    if k == listed.len() {
                        self.vertices.push(v);
                    }
                    k as u8
                });
                self.triangles.push(t);
                self.corners.push(corners);
            }
            self.nodes[at].vertex_count = (self.vertices.len() - first_vertex) as u16;
            return;
        }
        let (mut clo, mut chi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for &t in ids.iter() {
            clo = clo.min(bounds.centroids[t as usize]);
            chi = chi.max(bounds.centroids[t as usize]);
        }
        let axis = (chi - clo).max_position();
        let mid = ids.len() / 2;
        let key = |t: &u32| bounds.centroids[*t as usize][axis];
        ids.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
        let (first, second) = ids.split_at_mut(mid);
        self.split(positions, triangles, bounds, first);
        self.nodes[at].index = self.nodes.len() as u32;
        self.split(positions, triangles, bounds, second);
    }

    /// Calls `leaf` with each leaf that `reach` (given a node, what its parent settled and
    /// `state`) does not skip, with what it settled there, nearer child first as seen from `p`.
    #[inline(always)]
    fn for_each_leaf<S>(
        &self,
        p: Vec3,
        state: &mut S,
        mut reach: impl FnMut(&TreeNode, Reach, &S) -> Reach,
        mut leaf: impl FnMut(&TreeNode, Reach, &mut S),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [(0u32, Reach::Test); 64];
        let mut depth = 1;
        while depth > 0 {
            depth -= 1;
            let (at, parent) = stack[depth];
            let node = &self.nodes[at as usize];
            let settled = reach(node, parent, state);
            if settled == Reach::Skip {
                continue;
            }
            if node.triangle_count > 0 {
                leaf(node, settled, state);
            } else {
                let (first, second) = (at + 1, node.index);
                let centre = |i: u32| {
                    let n = &self.nodes[i as usize];
                    (n.lo + n.hi - 2.0 * p).length_squared()
                };
                let (nearer, farther) = if centre(second) < centre(first) {
                    (second, first)
                } else {
                    (first, second)
                };
                stack[depth] = (farther, settled);
                stack[depth + 1] = (nearer, settled);
                depth += 2;
            }
        }
    }

    /// `f` of each vertex of `leaf`, by its place in the leaf's vertex list.
    #[inline(always)]
    fn moved<T: Copy + Default>(
        &self,
        leaf: &TreeNode,
        positions: &[Vec3],
        f: impl Fn(Vec3) -> T,
    ) -> [T; 3 * LEAF_TRIANGLES] {
        let first = leaf.first_vertex as usize;
        let ids = &self.vertices[first..first + leaf.vertex_count as usize];
        let mut moved = [T::default(); 3 * LEAF_TRIANGLES];
        for (m, &i) in moved.iter_mut().zip(ids) {
            *m = f(positions[i as usize]);
        }
        moved
    }

    fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<TreeNode>()
            + self.triangles.len() * 7
            + self.vertices.len() * 4
    }
}

/// The far-field mesh: `ratio` of the triangles, welded by position first so UV seams do not
/// pin the simplifier.
/// How far above its surface a receiver looks from, as a share of the scene's diagonal: far
/// below any triangle's size, far above float32's rounding of tangent-space coordinates.
const RECEIVER_LIFT: f32 = 1.0 / 1_048_576.0;

/// How far in front of another part's surface through a receiver its origin is moved (a share
/// of the scene's diagonal): enough for the triangle test's determinant, which reads a
/// triangle within a millionth of its size of the origin as passing through it.
const CONTACT_CLEARANCE: f32 = 32.0 * RECEIVER_LIFT;

fn simplify(mesh: &Mesh, ratio: f32, max_error: f32) -> FarMesh {
    let (welded, indices) = mesh.welded();
    let target = ((mesh.triangles.len() as f32 * ratio) as usize).max(1) * 3;
    // The error bound (absolute, in scene units) stops the simplifier before it folds away
    // whole open parts to meet the triangle budget.
    let out = meshopt::simplify_decoder(
        &indices,
        &welded,
        target,
        max_error,
        meshopt::SimplifyOptions::ErrorAbsolute,
        None,
    );
    let triangles: Vec<[u32; 3]> = out.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let positions: Vec<Vec3> = welded.iter().map(|&p| Vec3::from_array(p)).collect();
    let bounds = Bounds::new(&positions, &triangles);
    FarMesh {
        tree: TriangleTree::new(&positions, &triangles, &bounds),
        bounds,
        positions,
        triangles,
    }
}

/// Rasterizes the parts of triangle `v` whose distance from `p` lies in `[inner, outer)`, by
/// splitting it into four until each part lies wholly inside or outside that band, or is no
/// larger than `smallest`. A small part that still crosses `inner` lies within the near radius,
/// which the full mesh covers, and is dropped; one that crosses only `outer` (`max_distance`) is
/// kept when its centroid lies within it. Midpoints are computed the same way from either side
/// of an edge, so the parts tile without cracks. Recursive (depth about log2(size/smallest))
/// rather than with a stack, so that the common case — a triangle wholly inside — allocates
/// nothing.
#[allow(clippy::too_many_arguments)]
fn rasterize_band<const W: usize>(
    tables: &Tables<W>,
    [a, b, c]: [Vec3; 3],
    p: Vec3,
    inner: f32,
    outer: f32,
    smallest: f32,
    local: &impl Fn(Vec3) -> Vec3,
    acc: &mut [u64; W],
) {
    let centroid = (a + b + c) / 3.0;
    let extent = a
        .distance(centroid)
        .max(b.distance(centroid))
        .max(c.distance(centroid));
    let dc = centroid.distance(p);
    if outer.is_finite()
        && (dc - extent >= outer || (dc >= outer && triangle_distance(p, [a, b, c]) >= outer))
    {
        return; // wholly beyond max_distance
    }
    let beyond_inner = inner <= 0.0
        || dc - extent >= inner
        || (dc >= inner && triangle_distance(p, [a, b, c]) >= inner);
    let within_outer =
        !outer.is_finite() || a.distance(p).max(b.distance(p)).max(c.distance(p)) <= outer;
    if beyond_inner && within_outer {
        tables.rasterize(local(a), local(b), local(c), acc);
        return;
    }
    if inner > 0.0 && dc + extent <= inner {
        return; // wholly within the near radius
    }
    // Far from the origin, midpoints stop shrinking once parts reach a few ulp of their
    // coordinates: subdividing further would loop forever (a 1 × 1 square at x = 1e5 did).
    let floor = 64.0 * f32::EPSILON * centroid.abs().max_element();
    if extent > smallest.max(floor) {
        let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
        for part in [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]] {
            rasterize_band(tables, part, p, inner, outer, smallest, local, acc);
        }
    } else if beyond_inner && dc < outer {
        tables.rasterize(local(a), local(b), local(c), acc);
    }
}

/// One receiver's results.
struct Value {
    visibility: f32,
    bent: Vec3,
    transfer: Option<Sh9>,
}

impl Prepared {
    /// The receiver's tangent frame and where it looks from, in that frame scaled by
    /// [`Prepared::unit`]: a point `q` of the scene lies at `(q − p)·unit`, in the frame, less
    /// `shift`.
    fn eye(&self, p: Vec3, n: Vec3, exact: bool) -> (Vec3, Vec3, Vec3) {
        let (t, b) = crate::sampling::orthonormal_basis(n);
        // Seen from just above the receiver (RECEIVER_LIFT of the scene's diagonal along its
        // normal, applied in tangent space where the subtraction is exact at any offset), so
        // that its own one-ring is rasterized like any other triangle: at a concave crease (the
        // inside edge of a box) the adjacent faces block what lies behind their planes.
        // A point receiver (a texel) was interpolated, so it lies off its surface by the
        // rounding of its coordinates: it looks from above that too, or its own triangle
        // hides the sky (far from the origin, texels read 0; a vertex lies exactly on its
        // triangles).
        let lift = if exact {
            RECEIVER_LIFT
        } else {
            RECEIVER_LIFT + 8.0 * f32::EPSILON * p.abs().max_element() * self.unit
        };
        // Not less than the reference's offset, and clear of other parts' surfaces that pass
        // through the receiver where parts touch, seen from their front as the reference sees
        // them ([`crate::raytrace::Bvh::contact_clearance`]): the triangle test cannot tell
        // which side of a plane through the origin it is on. They are moved far enough in front
        // (CONTACT_CLEARANCE) that even a triangle as large as the scene passes the test.
        let off = self.bvh.offset_distance(p);
        let lift = lift.max(off * self.unit);
        let clearance = self.bvh.contact_clearance(
            p + n * (lift / self.unit),
            0.5 * lift / self.unit,
            CONTACT_CLEARANCE / self.unit,
        ) * self.unit;
        let shift = Vec3::new(clearance.dot(t), clearance.dot(b), clearance.dot(n) + lift);
        (t, b, shift)
    }
}

impl HemiRasterAo {
    fn receiver<const W: usize>(
        &self,
        prep: &Prepared,
        tables: &Tables<W>,
        p: Vec3,
        n: Vec3,
        exact: bool,
    ) -> Value {
        if n == Vec3::ZERO {
            return Value {
                visibility: 1.0,
                bent: Vec3::ZERO,
                transfer: None,
            };
        }
        let (t, b) = crate::sampling::orthonormal_basis(n);
        let acc = self.mask(prep, tables, p, n, exact);
        let mut visible = [0u64; W];
        for w in 0..W {
            visible[w] = tables.disc[w] & !acc[w];
        }
        let seen: u32 = visible.iter().map(|w| w.count_ones()).sum();
        let frame = Mat3::from_cols(t, b, n);
        let (bent, transfer) = if self.settings.sh == ShMode::None {
            (frame * tables.first_moment(&visible), None)
        } else {
            let m = tables.moments(&visible, self.settings.sh == ShMode::Grey);
            let scale = 1.0 / tables.disc_count as f32;
            let second = frame * m.second * frame.transpose();
            let mut tr = sh::sum_from_moments(m.count, frame * m.first, second);
            tr.iter_mut().for_each(|x| *x *= scale);
            (frame * m.first, Some(tr))
        };
        Value {
            visibility: seen as f32 / tables.disc_count as f32,
            bent: bent.normalize_or_zero(),
            transfer,
        }
    }

    /// The occluded disc pixels of receiver `p` with normal `n` (not zero), in the tangent
    /// frame of [`crate::sampling::orthonormal_basis`].
    fn mask<const W: usize>(
        &self,
        prep: &Prepared,
        tables: &Tables<W>,
        p: Vec3,
        n: Vec3,
        exact: bool,
    ) -> [u64; W] {
        let (t, b, shift) = prep.eye(p, n, exact);
        let local = |q: Vec3| {
            let d = (q - p) * prep.unit;
            Vec3::new(d.dot(t), d.dot(b), d.dot(n)) - shift
        };
        let mut acc = [0u64; W];
        let mesh = &prep.mesh;
        // With max_distance, the parts of triangles beyond it are clipped away (to within a
        // mask pixel's footprint at that distance).
        let bound = self.settings.max_distance;
        let fine = bound / tables.side as f32;
        // Near: full-mesh triangles whose nearest point lies within the radius (all of them
        // with the far field off).
        let r = prep.radius;
        let full = &prep.full;
        let near = &prep.near;
        // A leaf vertex in tangent space, with its direction and pixel.
        let moved_corner = |q: Vec3| {
            let v = local(q);
            (v, tables.corner(v))
        };
        // A subtree below the lowest pixels, beyond max_distance, outside the shell or hidden
        // (every pixel it could reach is set already; near children go first) is skipped.
        let reach = |node: &TreeNode, parent: Reach, acc: &[u64; W], shell: Shell| {
            let distances = node.distances(p);
            let nearest = distances.0;
            if node.below(p, n, tables.lowest, nearest) || nearest >= bound * (1.0 + REACH_MARGIN) {
                return Reach::Skip;
            }
            let settled = if parent == Reach::All {
                Reach::All
            } else {
                shell.settle(node, distances)
            };
            if settled == Reach::Skip || tables.covered(acc, local(node.lo), local(node.hi)) {
                return Reach::Skip;
            }
            settled
        };
        near.for_each_leaf(
            p,
            &mut acc,
            |node, parent, acc| {
                let shell = Shell {
                    radius: r,
                    within: Reach::All,
                    within_extent: f32::INFINITY,
                    beyond: Reach::Skip,
                };
                reach(node, parent, acc, shell)
            },
            |leaf, settled, acc| {
                let entries =
                    leaf.index as usize..leaf.index as usize + leaf.triangle_count as usize;
                let wanted = |t: usize| {
                    settled == Reach::All
                        || full.nearer_than(
                            t,
                            mesh.triangles[t].map(|i| mesh.positions[i as usize]),
                            p,
                            r,
                        )
                };
                if bound.is_finite() {
                    for e in entries {
                        let t = near.triangles[e] as usize;
                        if wanted(t) {
                            let v = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
                            rasterize_band(tables, v, p, 0.0, bound, fine, &local, acc);
                        }
                    }
                    return;
                }
                let moved = near.moved(leaf, &mesh.positions, moved_corner);
                let (mut todo, footprints) = tables.may_set(&near.corners[entries.clone()], &moved);
                while todo != 0 {
                    let i = todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    let e = entries.start + i;
                    if wanted(near.triangles[e] as usize) {
                        let [a, b, c] = near.corners[e].map(|k| moved[k as usize].0);
                        tables.rasterize_within(a, b, c, footprints[i], acc);
                    }
                }
            },
        );
        // Far: simplified triangles whose nearest point lies beyond the overlap band.
        let far = &prep.far;
        let far_start = FAR_START * r;
        // A part no larger than this that comes within `far_start` lies wholly within the
        // near radius, which the full mesh covers: it may be dropped.
        let smallest = 0.5 * (r - far_start);
        if r.is_finite() && bound > far_start {
            far.tree.for_each_leaf(
                p,
                &mut acc,
                |node, parent, acc| {
                    let shell = Shell {
                        radius: far_start,
                        within: Reach::Skip,
                        within_extent: smallest,
                        beyond: Reach::All,
                    };
                    reach(node, parent, acc, shell)
                },
                |leaf, settled, acc| {
                    let entries =
                        leaf.index as usize..leaf.index as usize + leaf.triangle_count as usize;
                    if bound.is_finite() {
                        for e in entries {
                            let t = far.tree.triangles[e] as usize;
                            let v = far.triangles[t].map(|i| far.positions[i as usize]);
                            let smallest = smallest.min(fine);
                            rasterize_band(tables, v, p, far_start, bound, smallest, &local, acc);
                        }
                        return;
                    }
                    let moved = far.tree.moved(leaf, &far.positions, moved_corner);
                    let (todo, footprints) =
                        tables.may_set(&far.tree.corners[entries.clone()], &moved);
                    for (i, e) in entries.enumerate() {
                        let rasterize = |acc: &mut [u64; W]| {
                            if todo & (1 << i) != 0 {
                                let [a, b, c] = far.tree.corners[e].map(|k| moved[k as usize].0);
                                tables.rasterize_within(a, b, c, footprints[i], acc);
                            }
                        };
                        if settled == Reach::All {
                            rasterize(acc);
                            continue;
                        }
                        let t = far.tree.triangles[e] as usize;
                        let v = far.triangles[t].map(|i| far.positions[i as usize]);
                        if !far.bounds.nearer_than(t, v, p, far_start) {
                            rasterize(acc);
                        } else if todo & (1 << i) != 0 && far.bounds.extents[t] > smallest {
                            // A large simplified triangle reaching into the near region: keep
                            // its parts beyond the overlap band, or the region it spans beyond
                            // the near radius would be left empty. Its parts hold no pixel
                            // centre that it does not, so one that cannot set a pixel (most
                            // often the receiver's own surface, below its tangent plane) is
                            // not split at all.
                            let inf = f32::INFINITY;
                            rasterize_band(tables, v, p, far_start, inf, smallest, &local, acc);
                        }
                    }
                },
            );
        }
        acc
    }

    fn run<const W: usize>(
        &self,
        prep: &Prepared,
        tables: &Tables<W>,
        positions: &[Vec3],
        normals: &[Vec3],
        exact: bool,
        progress: Progress,
    ) -> AoOutput {
        const CHUNK: usize = 256;
        let values: Vec<Value> = positions
            .par_chunks(CHUNK)
            .zip(normals.par_chunks(CHUNK))
            .flat_map_iter(|(ps, ns)| {
                let out: Vec<Value> = ps
                    .iter()
                    .zip(ns)
                    .map(|(&p, &n)| self.receiver(prep, tables, p, n, exact))
                    .collect();
                progress(ps.len() as u64);
                out
            })
            .collect();
        let transfer: Option<Vec<Sh9>> = (self.settings.sh != ShMode::None).then(|| {
            values
                .iter()
                .zip(normals)
                .map(|(v, n)| {
                    v.transfer
                        .unwrap_or_else(|| sh::unoccluded_transfer(n.normalize_or_zero()))
                })
                .collect()
        });
        let radiance = match (&self.lighting, &transfer) {
            (Some(l), Some(t)) => Some(
                t.iter()
                    .map(|t| sh::dot_rgb(l, t).max(Vec3::ZERO))
                    .collect(),
            ),
            _ => None,
        };
        AoOutput {
            visibility: values.iter().map(|v| v.visibility).collect(),
            bent_normals: Some(values.iter().map(|v| v.bent).collect()),
            sh_transfer: transfer,
            radiance,
            ..AoOutput::default()
        }
    }
}

impl AoMethod for HemiRasterAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(PreparedHemiRaster {
            method: self.clone(),
            prep: self.build(scene),
        }))
    }
}

impl HemiRasterAo {
    fn build(&self, scene: &Scene) -> Prepared {
        let s = &self.settings;
        let mesh = Arc::clone(scene.world());
        let (lo, hi) = mesh.bounds();
        let diagonal = (hi - lo).length();
        let radius = s.near_radius * diagonal;
        let unit = if diagonal > 0.0 && diagonal.is_finite() {
            1.0 / diagonal
        } else {
            1.0
        };
        let full = Bounds::new(&mesh.positions, &mesh.triangles);
        let near = TriangleTree::new(&mesh.positions, &mesh.triangles, &full);
        let far = if radius.is_finite() && !mesh.triangles.is_empty() {
            simplify(&mesh, s.far_ratio, s.far_error * radius)
        } else {
            FarMesh::default()
        };
        let table = s.plane_table as usize;
        let tables = match s.mask {
            16 => TablesAny::M16(Tables::new(table)),
            32 => TablesAny::M32(Tables::new(table)),
            _ => TablesAny::M64(Tables::new(table)),
        };
        Prepared {
            mesh,
            bvh: Arc::clone(scene.bvh()),
            near,
            full,
            radius,
            unit,
            far,
            tables,
        }
    }
}

impl PreparedAo for PreparedHemiRaster {
    fn memory_bytes(&self) -> usize {
        // What the method keeps besides the input: the plane table, the triangles' bounds and
        // trees, and the far-field mesh.
        let p = &self.prep;
        let table = match &p.tables {
            TablesAny::M16(t) => t.planes.len() * 32,
            TablesAny::M32(t) => t.planes.len() * 128,
            TablesAny::M64(t) => t.planes.len() * 512,
        };
        let far = p.far.positions.len() * std::mem::size_of::<Vec3>()
            + p.far.triangles.len() * 12
            + p.far.bounds.memory_bytes()
            + p.far.tree.memory_bytes();
        table + p.full.memory_bytes() + p.near.memory_bytes() + far
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        self.prep = self.method.build(scene);
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let prep = &self.prep;
        let exact = matches!(receivers, Receivers::Vertices);
        let unit: Vec<Vec3>;
        let (positions, normals) = match receivers {
            Receivers::Vertices => (&prep.mesh.positions[..], &prep.mesh.normals[..]),
            Receivers::Points { positions, normals } => {
                if positions.len() != normals.len() {
                    return Err(Error::parameter(
                        "hemiraster: as many normals as points are needed",
                    ));
                }
                if positions.iter().chain(*normals).any(|v| !v.is_finite()) {
                    return Err(Error::parameter(
                        "hemiraster: receiver points and normals must be finite",
                    ));
                }
                // The tangent frame and the culling's distances and elevations take the normal
                // to be a unit vector; a caller's need not be (interpolated ones are shorter).
                unit = normals.iter().map(|n| n.normalize_or_zero()).collect();
                (*positions, &unit[..])
            }
            Receivers::Pixels { .. } | Receivers::Rendered(_) => {
                return Err(Error::parameter(
                    "hemiraster: vertex or point receivers only",
                ))
            }
        };
        Ok(match &prep.tables {
            TablesAny::M16(t) => self
                .method
                .run(prep, t, positions, normals, exact, progress),
            TablesAny::M32(t) => self
                .method
                .run(prep, t, positions, normals, exact, progress),
            TablesAny::M64(t) => self
                .method
                .run(prep, t, positions, normals, exact, progress),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    /// Masks against brute force: each disc pixel's direction cast against the triangle
    /// (Möller–Trumbore), for triangles above, across and below the tangent plane.
    #[test]
    fn masks_match_per_pixel_ray_casts() {
        let tables = Tables::<16>::new(257);
        let tris = [
            [
                Vec3::new(-0.5, -0.4, 1.0),
                Vec3::new(0.6, -0.3, 1.2),
                Vec3::new(0.1, 0.7, 0.9),
            ],
            // Crosses the tangent plane: only its upper part may show.
            [
                Vec3::new(-2.0, 0.5, -0.5),
                Vec3::new(2.0, 0.6, -0.4),
                Vec3::new(0.0, 0.8, 1.5),
            ],
            [
                Vec3::new(1.0, 0.0, 0.2),
                Vec3::new(3.0, 1.0, 0.3),
                Vec3::new(1.5, -2.0, 0.1),
            ],
            [
                Vec3::new(1.0, 0.0, -0.2),
                Vec3::new(3.0, 1.0, -0.3),
                Vec3::new(1.5, -2.0, -0.1),
            ],
        ];
        let mut total_pixels = 0;
        for [a, b, c] in tris {
            // Both windings give the same mask.
            for (a, b, c) in [(a, b, c), (a, c, b)] {
                let mut acc = [0u64; 16];
                tables.rasterize(a, b, c, &mut acc);
                let mut mismatches = 0;
                let mut covered = 0;
                for (bit, &d) in tables.dirs.iter().enumerate() {
                    if d == Vec3::ZERO {
                        continue;
                    }
                    let hit = ray_hits(d, a, b, c);
                    let set = acc[bit / 64] >> (bit % 64) & 1 == 1;
                    covered += hit as usize;
                    mismatches += (hit != set) as usize;
                }
                total_pixels += covered;
                // Only pixels whose centre lies within a table step of an edge may differ.
                assert!(mismatches <= covered / 20 + 4, "{mismatches} of {covered}");
            }
        }
        assert!(total_pixels > 200, "the triangles must cover pixels");
    }

    fn ray_hits(d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
        let (e1, e2) = (b - a, c - a);
        let pv = d.cross(e2);
        let det = e1.dot(pv);
        if det.abs() < 1e-12 {
            return false;
        }
        let tv = -a;
        let u = tv.dot(pv) / det;
        let qv = tv.cross(e1);
        let v = d.dot(qv) / det;
        let t = e2.dot(qv) / det;
        u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0
    }

    /// An umbrella of triangles around the receiver, reaching below its tangent plane, covers
    /// every disc pixel exactly once, even with a coarse plane table: shared edges neither
    /// crack nor overlap, and clipping at the tangent plane loses nothing.
    #[test]
    fn shared_edges_neither_crack_nor_overlap() {
        fn check<const W: usize>(table: usize) {
            let tables = Tables::<W>::new(table);
            let apex = Vec3::new(0.1, -0.05, 1.0);
            let ring: Vec<Vec3> = (0..7)
                .map(|i| {
                    let a = i as f32 * std::f32::consts::TAU / 7.0 + 0.1 * (i % 3) as f32;
                    Vec3::new(10.0 * a.cos(), 10.0 * a.sin(), -5.0)
                })
                .collect();
            let mut union = [0u64; W];
            let mut sum = 0;
            for i in 0..7 {
                let mut m = [0u64; W];
                tables.rasterize(apex, ring[i], ring[(i + 1) % 7], &mut m);
                sum += m.iter().map(|w| w.count_ones()).sum::<u32>();
                for w in 0..W {
                    union[w] |= m[w];
                }
            }
            assert_eq!(union, tables.disc, "table {table}: a crack");
            // Near the shared apex, quantized planes of different edges need not meet in one
            // point: a few pixels may be claimed twice (harmless under OR).
            assert!(
                (tables.disc_count..=tables.disc_count + 4).contains(&sum),
                "table {table}: {sum} pixels set, {} in the disc",
                tables.disc_count
            );
        }
        check::<4>(9);
        check::<16>(17);
        check::<16>(65);
        check::<64>(33);
    }

    /// Numbers in [0, 1] from a xorshift generator: the same for every run.
    fn uniform(seed: u32) -> impl FnMut() -> f32 {
        let mut state = seed;
        move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        }
    }

    #[test]
    fn floor_is_std_floor_over_the_pixel_range() {
        let mut x = -70.0f32;
        while x < 70.0 {
            for v in [x, x.next_up(), x.next_down(), x.round()] {
                let got = floor(Vec2::splat(v)).x;
                assert_eq!(got, v.floor(), "floor({v})");
                assert_eq!(ceil(Vec2::splat(v)).x, v.ceil(), "ceil({v})");
            }
            x += 0.0371;
        }
    }

    /// Every pixel centre a triangle's cone holds lies in [`Tables::centres`]'s bounds,
    /// for triangles from a tenth of a pixel to half the hemisphere wide, at the zenith
    /// and grazing the horizon.
    #[test]
    fn pixel_centre_bounds_hold_every_centre_of_the_cone() {
        let tables = Tables::<16>::new(65);
        let mut next = uniform(12345);
        let (mut tested, mut held) = (0, 0);
        for k in 0..4000 {
            let size = [0.003, 0.03, 0.3, 1.0][k % 4];
            let centre = Vec3::new(next() * 2.0 - 1.0, next() * 2.0 - 1.0, next() * 1.2 - 0.1);
            let v =
                [0; 3].map(|_| centre + Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * size);
            let u = v.map(|v| tables.corner(v).0);
            let (bounded, _, first, last) = tables.centres(u);
            if !bounded {
                continue;
            }
            tested += 1;
            for (bit, &d) in tables.dirs.iter().enumerate() {
                if d != Vec3::ZERO && ray_hits(d, v[0], v[1], v[2]) {
                    let (col, row) = ((bit % tables.side) as f32, (bit / tables.side) as f32);
                    held += 1;
                    assert!(
                        (first.x..=last.x).contains(&col) && (first.y..=last.y).contains(&row),
                        "pixel ({col}, {row}) outside {first}..{last} for {v:?}"
                    );
                }
            }
        }
        assert!(
            tested > 3000 && held > 1000,
            "{tested} triangles, {held} pixels"
        );
    }

    /// A box [`Tables::covered`] calls hidden holds no triangle that would set a pixel: behind
    /// a large occluder, boxes of many sizes and places (many straddling its silhouette), and
    /// triangles inside them.
    #[test]
    fn a_hidden_box_holds_nothing_that_shows() {
        let tables = Tables::<16>::new(65);
        let mut acc = [0u64; 16];
        let occluder = [
            Vec3::new(-1.0, -0.8, 1.0),
            Vec3::new(1.2, -0.5, 1.1),
            Vec3::new(0.1, 1.0, 0.9),
        ];
        tables.rasterize(occluder[0], occluder[1], occluder[2], &mut acc);
        let mut next = uniform(987654);
        let (mut hidden, mut shown) = (0, 0);
        for k in 0..3000 {
            let size = [0.05, 0.2, 0.6][k % 3];
            let centre = Vec3::new(next() * 4.0 - 2.0, next() * 4.0 - 2.0, 1.5 + next() * 2.0);
            let half = Vec3::new(next(), next(), next()) * size;
            let (lo, hi) = (centre - half, centre + half);
            if !tables.covered(&acc, lo, hi) {
                continue;
            }
            hidden += 1;
            for _ in 0..20 {
                let v = [0; 3].map(|_| lo + (hi - lo) * Vec3::new(next(), next(), next()));
                let mut after = acc;
                tables.rasterize(v[0], v[1], v[2], &mut after);
                shown += (after != acc) as usize;
            }
        }
        assert!(hidden > 300, "{hidden} boxes hidden");
        assert_eq!(shown, 0, "triangles in hidden boxes set pixels");
    }

    /// The tree's culling (below the lowest pixels' elevation, hidden behind what is set,
    /// holding no pixel centre) sets no pixel that rasterizing every triangle does not, and
    /// drops only pixels that the plane table's quantization claimed beyond the cones of the
    /// triangles that claimed them: the ray through such a pixel's centre meets none of
    /// them. It may meet another triangle whose own quantized mask misses the pixel (the
    /// table errs both ways at edges), so the culled mask can read that pixel open where the
    /// exact cones would not: counted, and bounded here at one in 20,000 set pixels. On a
    /// scene of a bumpy ground, a sphere half sunk into it and a box over them, at every
    /// vertex, with 32² and 64² masks.
    #[test]
    fn the_tree_culls_only_what_could_not_show() {
        fn check<const W: usize>(method: &HemiRasterAo, prep: &Prepared, tables: &Tables<W>) {
            let side = tables.side as f32;
            let mesh = &prep.mesh;
            let (mut dropped, mut covered, mut set, mut receivers) = (0, 0, 0, 0);
            for (&p, &n) in mesh.positions.iter().zip(&mesh.normals) {
                if n == Vec3::ZERO {
                    continue;
                }
                let culled = method.mask(prep, tables, p, n, true);
                let (t, b, shift) = prep.eye(p, n, true);
                let local = |q: Vec3| {
                    let d = (q - p) * prep.unit;
                    Vec3::new(d.dot(t), d.dot(b), d.dot(n)) - shift
                };
                let triangles: Vec<[Vec3; 3]> = mesh
                    .triangles
                    .iter()
                    .map(|tri| tri.map(|i| local(mesh.positions[i as usize])))
                    .collect();
                // Every triangle above the tangent plane as the method rasterized it before
                // any culling: per pixel over its corners' pixel box widened by half a pixel,
                // or through the plane table.
                let masks: Vec<[u64; W]> = triangles
                    .iter()
                    .map(|&[a, b, c]| {
                        let mut m = [0u64; W];
                        if a.z <= 0.0 && b.z <= 0.0 && c.z <= 0.0 {
                            return m;
                        }
                        let q = [a, b, c].map(|v| tables.corner(v).1);
                        let lo = (q[0].min(q[1]).min(q[2]) - 0.5).ceil().max(Vec2::ZERO);
                        let hi = (q[0].max(q[1]).max(q[2]) + 0.5)
                            .floor()
                            .min(Vec2::splat(side - 1.0));
                        if lo.x <= hi.x && lo.y <= hi.y {
                            let span = hi - lo + 1.0;
                            let small = span.x * span.y <= SMALL_PIXELS;
                            tables.rasterize_within(a, b, c, Footprint { lo, hi, small }, &mut m);
                        }
                        m
                    })
                    .collect();
                for w in 0..W {
                    let every = masks.iter().fold(0, |acc, m| acc | m[w]) & tables.disc[w];
                    assert_eq!(culled[w] & !every, 0, "a pixel set that no triangle sets");
                    let mut lost = every & !culled[w];
                    while lost != 0 {
                        let bit = lost.trailing_zeros();
                        lost &= lost - 1;
                        let d = tables.dirs[w * 64 + bit as usize];
                        for (k, &[a, b, c]) in triangles.iter().enumerate() {
                            let claimed = masks[k][w] >> bit & 1 == 1;
                            let hit = ray_hits(d, a, b, c);
                            assert!(!(claimed && hit), "pixel {bit} of word {w} dropped at {p}");
                        }
                        covered += triangles.iter().any(|&[a, b, c]| ray_hits(d, a, b, c)) as usize;
                        dropped += 1;
                    }
                    set += every.count_ones() as usize;
                }
                receivers += 1;
            }
            assert!(
                receivers > 1000 && set > 50_000,
                "{receivers} receivers, {set} pixels"
            );
            assert!(dropped * 500 <= set, "{dropped} of {set} pixels dropped");
            assert!(
                covered * 20_000 <= set,
                "{covered} of {set} pixels covered, dropped"
            );
        }
        let mut ground = shapes::plane_grid(Vec3::ZERO, 2.0, 24);
        for p in &mut ground.positions {
            p.y = 0.05 * (7.0 * p.x).sin() * (5.0 * p.z).cos();
        }
        let meshes = vec![
            ground,
            shapes::uv_sphere(Vec3::new(0.3, 0.1, -0.2), 0.5, 14, 28),
            shapes::box_mesh(Vec3::new(-1.2, 0.3, -0.6), Vec3::new(-0.4, 0.9, 0.4), false),
        ];
        let scene = Scene::from_meshes(meshes);
        for params in ["near_radius=inf", "near_radius=inf,mask=64"] {
            let method = HemiRasterAo::from_params(&Params::parse_list(params).unwrap()).unwrap();
            let prep = method.build(&scene);
            match &prep.tables {
                TablesAny::M32(tables) => check(&method, &prep, tables),
                TablesAny::M64(tables) => check(&method, &prep, tables),
                TablesAny::M16(_) => unreachable!(),
            }
        }
    }
}
