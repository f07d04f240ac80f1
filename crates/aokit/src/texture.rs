//! Texture-space receivers: the texels of a mesh's UV layout, and what baking them needs —
//! conservative rasterization into UV space, dilation across seams, an edge-aware denoise.
//!
//! Conventions: a `size × size` texture, texel `(x, y)` covers `[x, x+1] × [y, y+1]` in pixel
//! units of `uv · size`, row 0 at the top (glTF's UV origin). A texel is *covered* when any
//! triangle overlaps its square (not only its centre), so thin triangles still get texels. Each
//! covered texel carries `s × s` sample points (supersampling); each point belongs to the triangle
//! closest to it in UV space (distance 0 when inside, first triangle wins ties) and lies at the
//! closest point of that triangle, so points outside a triangle's interior stay on its surface.
//! A point on the contact line where parts meet (a wall's border texel on the floor) lies on
//! the other part's surface too; its rays see that surface from the open side, as the vertices'
//! do ([`crate::raytrace::Bvh::contact_clearance`]).
//! Texel centres map back to the surface point whose UV is the centre (tested round trip).
//!
//! UV tiles: tile `(u, v)` is `[u, u+1] × [v, v+1]` in UV space with v counted *upwards*, as
//! UDIM numbers tiles (1001 + u + 10·v) and as Blender shows UV space; aokit's UVs are stored
//! with v downwards (glTF's convention; OBJ/PLY are flipped on reading), so tile `(u, v)` holds
//! the stored UVs `[u, u+1] × [−v, 1−v]`. [`Tiling::Wrap`] shifts each triangle by its home
//! tile ([`home_tiles`]: its UV island's) into tile (0, 0) and clips it there, so a layout moved
//! by whole tiles bakes exactly as it would in `[0, 1]²`; the part of a triangle beyond its
//! tile's edge is not baked (as before for triangles that overhang `[0, 1]²`).
//! [`Tiling::Only`] bakes one tile: every triangle overlapping it, shifted by that tile and
//! clipped to it, so a triangle straddling tiles is baked in each, each part where a UDIM
//! renderer reads it.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use glam::{Vec2, Vec3};

/// One sample point of a covered texel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TexelSample {
    /// Texel index, `y · size + x`.
    pub texel: u32,
    pub triangle: u32,
    /// Barycentric coordinates of the point on `triangle`.
    pub bary: [f32; 3],
}

/// The sample points of a UV layout, with their surface positions and normals.
#[derive(Debug, Clone)]
pub struct TexelLayout {
    pub size: u32,
    pub supersample: u32,
    pub samples: Vec<TexelSample>,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// Triangles skipped because their UV triangle has no area.
    pub degenerate_uv_triangles: usize,
}

/// Largest texture side accepted (a 16384² float texture is 1 GiB).
pub const MAX_SIZE: u32 = 16384;

/// A UV tile: `[u, u+1] × [v, v+1]` with v counted upwards (see the module's notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct UvTile {
    pub u: i32,
    pub v: i32,
}

impl UvTile {
    /// The tile holding a (stored, v-down) UV point.
    pub fn of_point(uv: [f64; 2]) -> UvTile {
        UvTile {
            u: floor_i32(uv[0]),
            v: floor_i32(1.0 - uv[1]),
        }
    }

    /// The tiles a UV triangle's bounding box overlaps, as `(lowest, highest)` corners
    /// (inclusive); a box that only touches a tile's edge does not overlap it.
    pub fn overlapped(uv: &[Vec2; 3]) -> (UvTile, UvTile) {
        let lo = uv[0].min(uv[1]).min(uv[2]);
        let hi = uv[0].max(uv[1]).max(uv[2]);
        let (u0, u1) = (lo.x as f64, hi.x as f64);
        // Upward v spans [1 − hi.y, 1 − lo.y].
        let (v0, v1) = (1.0 - hi.y as f64, 1.0 - lo.y as f64);
        let last = |a: f64, b: f64| floor_i32(a).max(ceil_i32(b) - 1);
        (
            UvTile {
                u: floor_i32(u0),
                v: floor_i32(v0),
            },
            UvTile {
                u: last(u0, u1),
                v: last(v0, v1),
            },
        )
    }

    /// The UDIM number, 1001 + u + 10·v, for u in 0..=9 and v in 0..=99 (1001..=1999).
    pub fn udim(self) -> Option<u32> {
        ((0..10).contains(&self.u) && (0..100).contains(&self.v))
            .then(|| 1001 + self.u as u32 + 10 * self.v as u32)
    }

    /// What is subtracted from a stored (v-down) UV to bring this tile to `[0, 1]²`.
    fn offset(self) -> [f64; 2] {
        [self.u as f64, -self.v as f64]
    }
}

fn floor_i32(x: f64) -> i32 {
    x.floor().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

fn ceil_i32(x: f64) -> i32 {
    x.ceil().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// Which part of UV space a [`TexelLayout`] bakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tiling {
    /// Every triangle, shifted by its home tile ([`home_tiles`]) into `[0, 1]²` and clipped there.
    #[default]
    Wrap,
    /// The triangles overlapping one tile, shifted by it and clipped to it.
    Only(UvTile),
}

/// Where a mesh's UV triangles lie, over its triangles with a UV area (degenerate ones left out).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UvTiles {
    /// Triangles per home tile ([`home_tiles`]: what [`Tiling::Wrap`] shifts by, and the tiles
    /// `--udim` writes).
    pub home: std::collections::BTreeMap<UvTile, usize>,
    /// Triangles per tile their UV bounding box overlaps (what [`Tiling::Only`] bakes).
    pub overlapped: std::collections::BTreeMap<UvTile, usize>,
    /// Triangles whose bounding box overlaps more than one tile.
    pub straddling: usize,
    /// Triangles without a UV area.
    pub degenerate: usize,
}

impl UvTiles {
    /// The tiles of `mesh`'s corner UVs, degenerate meaning no area in a `size × size`
    /// texture. Errors if the mesh has no UVs.
    pub fn of(mesh: &Mesh, size: u32) -> Result<UvTiles> {
        let uvs = corner_uvs(mesh)?;
        let homes = home_tiles(mesh)?;
        let mut t = UvTiles::default();
        for (corner, &home) in uvs.iter().zip(&homes) {
            if uv_degenerate(corner, size) {
                t.degenerate += 1;
                continue;
            }
            *t.home.entry(home).or_default() += 1;
            let (lo, hi) = UvTile::overlapped(corner);
            if lo != hi {
                t.straddling += 1;
            }
            // A huge UV triangle would name millions of tiles: count at most 100 per axis.
            for v in lo.v..=hi.v.min(lo.v.saturating_add(99)) {
                for u in lo.u..=hi.u.min(lo.u.saturating_add(99)) {
                    *t.overlapped.entry(UvTile { u, v }).or_default() += 1;
                }
            }
        }
        Ok(t)
    }

    /// Whether [`Tiling::Wrap`] moves any triangle (some home tile is not (0, 0)).
    pub fn wrapped(&self) -> bool {
        self.home.keys().any(|&k| k != UvTile { u: 0, v: 0 })
    }
}

/// Each triangle's home tile: the tile holding the centre of the UV bounding box of its UV
/// island, an island being the triangles joined through corners that share a vertex and its UV.
/// An island moves as a whole, so one that overhangs its tile a little (spot's islands reach
/// u = −0.05) stays where it is, and moving a layout by whole tiles moves every home with it.
pub fn home_tiles(mesh: &Mesh) -> Result<Vec<UvTile>> {
    let uvs = corner_uvs(mesh)?;
    let n = uvs.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut first: std::collections::HashMap<(u32, [u32; 2]), usize> =
        std::collections::HashMap::with_capacity(n * 2);
    for (t, (tri, corner)) in mesh.triangles.iter().zip(uvs).enumerate() {
        for k in 0..3 {
            let key = (tri[k], corner[k].to_array().map(f32::to_bits));
            let other = *first.entry(key).or_insert(t);
            let (a, b) = (find(&mut parent, t), find(&mut parent, other));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut lo = vec![[f64::INFINITY; 2]; n];
    let mut hi = vec![[f64::NEG_INFINITY; 2]; n];
    for (t, corner) in uvs.iter().enumerate() {
        let r = find(&mut parent, t);
        for uv in corner {
            for (d, x) in [uv.x as f64, uv.y as f64].into_iter().enumerate() {
                lo[r][d] = lo[r][d].min(x);
                hi[r][d] = hi[r][d].max(x);
            }
        }
    }
    Ok((0..n)
        .map(|t| {
            let r = find(&mut parent, t);
            UvTile::of_point([0.5 * (lo[r][0] + hi[r][0]), 0.5 * (lo[r][1] + hi[r][1])])
        })
        .collect())
}

fn corner_uvs(mesh: &Mesh) -> Result<&Vec<[Vec2; 3]>> {
    mesh.corner_uvs.as_ref().ok_or_else(|| {
        Error::format("has no texture coordinates: bake per vertex instead (omit --texture)")
    })
}

/// No UV area at texture size `size` (the rasterizer's test, before any tile shift).
fn uv_degenerate(uv: &[Vec2; 3], size: u32) -> bool {
    let p = uv.map(|uv| uv * size as f32);
    (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() < 1e-12
}

impl TexelLayout {
    /// Rasterizes `mesh`'s corner UVs into a `size × size` texture with `supersample²` points
    /// per texel, each triangle wrapped into `[0, 1]²` ([`Tiling::Wrap`]). Errors if the mesh
    /// has no UVs.
    pub fn new(mesh: &Mesh, size: u32, supersample: u32) -> Result<TexelLayout> {
        Self::new_tiled(mesh, size, supersample, Tiling::Wrap)
    }

    /// As [`TexelLayout::new`], baking the part of UV space `tiling` names.
    pub fn new_tiled(
        mesh: &Mesh,
        size: u32,
        supersample: u32,
        tiling: Tiling,
    ) -> Result<TexelLayout> {
        let uvs = corner_uvs(mesh)?;
        if size == 0 || size > MAX_SIZE {
            return Err(Error::parameter(format!(
                "texture size {size} is not in 1..={MAX_SIZE}"
            )));
        }
        if supersample == 0 || supersample > 8 {
            return Err(Error::parameter(format!(
                "supersample {supersample} is not in 1..=8"
            )));
        }
        let s = supersample as usize;
        let n = size as usize;
        let points = n * n * s * s;
        let mut best = vec![f32::INFINITY; points];
        let mut owner = vec![(u32::MAX, [0f32; 3]); points];
        let mut degenerate = 0;
        let scale = size as f32;
        let homes = match tiling {
            Tiling::Wrap => home_tiles(mesh)?,
            Tiling::Only(_) => Vec::new(),
        };
        for (t, corner) in uvs.iter().enumerate() {
            let tile = match tiling {
                Tiling::Wrap => homes[t],
                Tiling::Only(tile) => {
                    let (lo, hi) = UvTile::overlapped(corner);
                    if !(lo.u..=hi.u).contains(&tile.u) || !(lo.v..=hi.v).contains(&tile.v) {
                        continue;
                    }
                    tile
                }
            };
            // In f64, so that a whole-tile shift is exact: for tile (0, 0) this is the f32
            // product `uv · size` (the f64 product of two f32s is exact, then rounded once).
            let [du, dv] = tile.offset();
            let p = corner.map(|uv| {
                Vec2::new(
                    ((uv.x as f64 - du) * scale as f64) as f32,
                    ((uv.y as f64 - dv) * scale as f64) as f32,
                )
            });
            if (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() < 1e-12 {
                degenerate += 1;
                continue;
            }
            let lo = p[0].min(p[1]).min(p[2]);
            let hi = p[0].max(p[1]).max(p[2]);
            let (x0, y0) = (
                lo.x.floor().max(0.0) as usize,
                lo.y.floor().max(0.0) as usize,
            );
            let (x1, y1) = ((hi.x.ceil() as usize).min(n), (hi.y.ceil() as usize).min(n));
            if lo.x >= scale || lo.y >= scale || hi.x < 0.0 || hi.y < 0.0 {
                continue;
            }
            for y in y0..y1 {
                for x in x0..x1 {
                    if !square_overlaps_triangle(x as f32, y as f32, &p) {
                        continue;
                    }
                    for j in 0..s {
                        for i in 0..s {
                            let q = Vec2::new(
                                x as f32 + (i as f32 + 0.5) / s as f32,
                                y as f32 + (j as f32 + 0.5) / s as f32,
                            );
                            let (dist, bary) = closest_point(&p, q);
                            let k = ((y * n + x) * s + j) * s + i;
                            if dist < best[k] {
                                best[k] = dist;
                                owner[k] = (t as u32, bary);
                            }
                        }
                    }
                }
            }
        }
        let mut samples = Vec::new();
        for (k, &(tri, bary)) in owner.iter().enumerate() {
            if tri != u32::MAX {
                samples.push(TexelSample {
                    texel: (k / (s * s)) as u32,
                    triangle: tri,
                    bary,
                });
            }
        }
        let (positions, normals) = samples
            .iter()
            .map(|smp| {
                let [a, b, c] = mesh.triangles[smp.triangle as usize].map(|i| i as usize);
                let [wa, wb, wc] = smp.bary;
                let pos = mesh.positions[a] * wa + mesh.positions[b] * wb + mesh.positions[c] * wc;
                let face = (mesh.positions[b] - mesh.positions[a])
                    .cross(mesh.positions[c] - mesh.positions[a])
                    .normalize_or_zero();
                let nrm = (mesh.normals[a] * wa + mesh.normals[b] * wb + mesh.normals[c] * wc)
                    .try_normalize()
                    .unwrap_or(face);
                (pos, nrm)
            })
            .unzip();
        Ok(TexelLayout {
            size,
            supersample,
            samples,
            positions,
            normals,
            degenerate_uv_triangles: degenerate,
        })
    }

    /// Keeps the samples on triangles `keep` marks (per triangle of the mesh the layout was made
    /// from): the others' texels are left uncovered, as if those triangles had no UVs.
    pub fn retain_triangles(&mut self, keep: &[bool]) {
        let mut k = 0;
        let kept: Vec<bool> = self
            .samples
            .iter()
            .map(|s| keep.get(s.triangle as usize).copied().unwrap_or(true))
            .collect();
        self.samples.retain(|_| {
            k += 1;
            kept[k - 1]
        });
        let mut it = kept.iter();
        self.positions
            .retain(|_| *it.next().expect("one flag per sample"));
        let mut it = kept.iter();
        self.normals
            .retain(|_| *it.next().expect("one flag per sample"));
    }

    /// Averages per-sample values into per-texel ones: `(values, covered)`, both `size²` long.
    pub fn resolve<T>(&self, per_sample: &[T]) -> (Vec<T>, Vec<bool>)
    where
        T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
    {
        let n = (self.size as usize).pow(2);
        let mut sum = vec![T::default(); n];
        let mut count = vec![0u32; n];
        for (smp, &v) in self.samples.iter().zip(per_sample) {
            sum[smp.texel as usize] = sum[smp.texel as usize] + v;
            count[smp.texel as usize] += 1;
        }
        let covered: Vec<bool> = count.iter().map(|&c| c > 0).collect();
        let values = sum
            .into_iter()
            .zip(&count)
            .map(|(s, &c)| if c > 0 { s * (1.0 / c as f32) } else { s })
            .collect();
        (values, covered)
    }

    /// Number of covered texels.
    pub fn covered_texels(&self) -> usize {
        let mut last = u32::MAX;
        let mut count = 0;
        for s in &self.samples {
            if s.texel != last {
                count += 1;
                last = s.texel;
            }
        }
        count
    }
}

/// Conservative test: does the texel square `[x, x+1] × [y, y+1]` overlap the triangle?
/// Separating axes: the triangle's bounding box (checked by the caller's loop bounds, again
/// here) and each edge's normal.
fn square_overlaps_triangle(x: f32, y: f32, p: &[Vec2; 3]) -> bool {
    let lo = p[0].min(p[1]).min(p[2]);
    let hi = p[0].max(p[1]).max(p[2]);
    if hi.x < x || lo.x > x + 1.0 || hi.y < y || lo.y > y + 1.0 {
        return false;
    }
    let orientation = (p[1] - p[0]).perp_dot(p[2] - p[0]).signum();
    let corners = [
        Vec2::new(x, y),
        Vec2::new(x + 1.0, y),
        Vec2::new(x, y + 1.0),
        Vec2::new(x + 1.0, y + 1.0),
    ];
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        let e = b - a;
        // Inside is where orientation · perp_dot(e, q − a) ≥ 0; the square is outside this
        // edge only if all four corners are.
        if corners
            .iter()
            .all(|&c| orientation * e.perp_dot(c - a) < 0.0)
        {
            return false;
        }
    }
    true
}

/// Distance from `q` to the triangle `p` and the barycentrics of the closest point.
fn closest_point(p: &[Vec2; 3], q: Vec2) -> (f32, [f32; 3]) {
    let bary = barycentric(p, q);
    if bary.iter().all(|&w| w >= 0.0) {
        return (0.0, bary);
    }
    let mut best = (f32::INFINITY, [0.0; 3]);
    for k in 0..3 {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        let e = b - a;
        let t = ((q - a).dot(e) / e.length_squared().max(f32::MIN_POSITIVE)).clamp(0.0, 1.0);
        let c = a + e * t;
        let d = c.distance(q);
        if d < best.0 {
            let mut w = [0.0; 3];
            w[k] = 1.0 - t;
            w[(k + 1) % 3] = t;
            best = (d, w);
        }
    }
    best
}

fn barycentric(p: &[Vec2; 3], q: Vec2) -> [f32; 3] {
    let area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
    let w1 = (q - p[0]).perp_dot(p[2] - p[0]) / area;
    let w2 = (p[1] - p[0]).perp_dot(q - p[0]) / area;
    [1.0 - w1 - w2, w1, w2]
}

/// Grows covered regions into empty texels by `margin` rings (Blender's "extend" margin): each
/// ring gives every empty texel next to a filled one the mean of its filled 8-neighbours.
/// `filled` is updated; texels farther than `margin` from any covered texel stay empty.
pub fn dilate<T>(values: &mut [T], filled: &mut [bool], size: u32, margin: u32)
where
    T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    let n = size as usize;
    let mut frontier: Vec<usize> = Vec::new();
    for _ in 0..margin {
        frontier.clear();
        for y in 0..n {
            for x in 0..n {
                if !filled[y * n + x] && neighbours(x, y, n).any(|k| filled[k]) {
                    frontier.push(y * n + x);
                }
            }
        }
        if frontier.is_empty() {
            break;
        }
        let grown: Vec<T> = frontier
            .iter()
            .map(|&k| {
                let (x, y) = (k % n, k / n);
                let (mut sum, mut c) = (T::default(), 0u32);
                for j in neighbours(x, y, n).filter(|&j| filled[j]) {
                    sum = sum + values[j];
                    c += 1;
                }
                sum * (1.0 / c as f32)
            })
            .collect();
        for (&k, v) in frontier.iter().zip(grown) {
            values[k] = v;
            filled[k] = true;
        }
    }
}

fn neighbours(x: usize, y: usize, n: usize) -> impl Iterator<Item = usize> {
    (-1i64..=1)
        .flat_map(move |dy| (-1i64..=1).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| dx != 0 || dy != 0)
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            (nx >= 0 && ny >= 0 && (nx as usize) < n && (ny as usize) < n)
                .then(|| ny as usize * n + nx as usize)
        })
}

/// Edge-aware denoise of covered texels, gathered on the surface rather than in UV space, so
/// that UV seams and island borders are not edges of the filter.
///
/// Each covered texel's neighbours are the covered texels whose surface points lie within
/// `(radius + ½) · h` of its own (`h`: the median distance between the surface points of
/// texels adjacent in a row; a spatial hash finds them), wherever they are in the atlas: a
/// texel at a seam sees the surface on both sides of it, from whichever island holds it, and
/// the two sides of the seam get the same neighbourhood and so nearly the same value. Weights
/// fall off with the distance (Gaussian, σ = 2h) and with normal difference (`max(0, n·n')⁸`),
/// so values do not bleed across creases or between parts that only touch. The texel's value
/// is then a weighted *local linear* fit over its tangent plane (value ≈ a + b·x + c·y,
/// the result `a`), not a weighted mean: where the neighbourhood is one-sided (a border that
/// is a real edge of the surface, or where parts meet, where AO changes fastest) a mean is
/// pulled towards the values inside and dilation would spread that bias across the margin;
/// the linear fit is unbiased for a linear change, and on a symmetric neighbourhood it is the
/// mean. Where the fit is ill-posed (too few or collinear neighbours) the weighted mean is
/// used; the result stays within the range of the values it was fitted to.
///
/// Uncovered texels (the margin) are never read and are returned as given: the caller grows
/// the margin from the filtered texels afterwards ([`dilate`]). Each texel's sums run over its
/// neighbours in texel order, so the result does not depend on the thread count.
pub fn denoise(
    values: &[f32],
    covered: &[bool],
    positions: &[Vec3],
    normals: &[Vec3],
    size: u32,
    radius: u32,
) -> Vec<f32> {
    use rayon::prelude::*;
    let n = size as usize;
    let mut gaps: Vec<f32> = Vec::new();
    for y in 0..n {
        for x in 0..n.saturating_sub(1) {
            let (a, b) = (y * n + x, y * n + x + 1);
            if covered[a] && covered[b] {
                gaps.push(positions[a].distance(positions[b]));
            }
        }
    }
    if gaps.is_empty() || radius == 0 {
        return values.to_vec();
    }
    let mid = gaps.len() / 2;
    let h = *gaps.select_nth_unstable_by(mid, f32::total_cmp).1;
    if !(h > 0.0 && h.is_finite()) {
        return values.to_vec();
    }
    let reach = (radius as f32 + 0.5) * h;
    let sigma = 2.0 * h;
    let inv_2s2 = 1.0 / (2.0 * sigma * sigma);
    // Covered texels by hash cell of side `reach`, each cell's list in texel order.
    let cell = |p: Vec3| (p / reach).floor().as_ivec3();
    let mut grid: std::collections::HashMap<glam::IVec3, Vec<u32>> =
        std::collections::HashMap::new();
    for (k, _) in covered.iter().enumerate().filter(|(_, &c)| c) {
        grid.entry(cell(positions[k])).or_default().push(k as u32);
    }
    let filtered = |k: usize| -> f32 {
        let (p, nk) = (positions[k], normals[k]);
        let (t, b) = nk.normalize_or(Vec3::Z).any_orthonormal_pair();
        let home = cell(p);
        let mut near: Vec<u32> = Vec::new();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = grid.get(&(home + glam::IVec3::new(dx, dy, dz))) {
                        near.extend(list.iter().filter(|&&j| {
                            positions[j as usize].distance_squared(p) <= reach * reach
                        }));
                    }
                }
            }
        }
        near.sort_unstable();
        // Normal equations of the fit in [1, x, y] (x, y: tangent offsets in units of reach).
        let mut m = glam::DMat3::ZERO;
        let mut rhs = glam::DVec3::ZERO;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &j in &near {
            let j = j as usize;
            let d = positions[j] - p;
            let w = (-d.length_squared() * inv_2s2).exp() * nk.dot(normals[j]).max(0.0).powi(8);
            if w <= 0.0 {
                continue;
            }
            let basis = glam::DVec3::new(1.0, (d.dot(t) / reach) as f64, (d.dot(b) / reach) as f64);
            let w = w as f64;
            m += glam::DMat3::from_cols(basis * basis.x, basis * basis.y, basis * basis.z) * w;
            rhs += basis * (w * values[j] as f64);
            lo = lo.min(values[j]);
            hi = hi.max(values[j]);
        }
        let weight = m.x_axis.x;
        if weight <= 0.0 {
            return values[k];
        }
        let mean = (rhs.x / weight) as f32;
        // Well posed when the offsets' weighted covariance is not degenerate relative to the
        // total weight (scale-free: offsets are in units of the reach).
        let det = m.determinant();
        let fit = if det > 1e-4 * weight.powi(3) {
            (m.inverse() * rhs).x as f32
        } else {
            mean
        };
        let fit = if fit.is_finite() { fit } else { mean };
        fit.clamp(lo, hi)
    };
    (0..n * n)
        .into_par_iter()
        .map(|k| if covered[k] { filtered(k) } else { values[k] })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(uv_scale: f32) -> Mesh {
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 1.0), Vec3::Z];
        let uv = vec![
            Vec2::ZERO,
            Vec2::new(uv_scale, 0.0),
            Vec2::new(uv_scale, uv_scale),
            Vec2::new(0.0, uv_scale),
        ];
        Mesh::from_parts(p, vec![[0, 2, 1], [0, 3, 2]], None, Some(uv))
            .unwrap()
            .0
    }

    /// Dropping a triangle's samples uncovers its texels and keeps the others' with their
    /// positions and normals in step.
    #[test]
    fn retained_triangles_keep_their_samples_in_step() {
        let m = quad(1.0);
        let full = TexelLayout::new(&m, 16, 1).unwrap();
        let mut half = full.clone();
        half.retain_triangles(&[true, false]);
        assert!(!half.samples.is_empty() && half.samples.len() < full.samples.len());
        assert!(half.samples.iter().all(|s| s.triangle == 0));
        assert_eq!(half.positions.len(), half.samples.len());
        assert_eq!(half.normals.len(), half.samples.len());
        for (s, p) in half.samples.iter().zip(&half.positions) {
            let k = full.samples.iter().position(|f| f == s).unwrap();
            assert_eq!(*p, full.positions[k]);
        }
    }

    #[test]
    fn a_full_square_covers_every_texel_once() {
        let m = quad(1.0);
        let layout = TexelLayout::new(&m, 16, 1).unwrap();
        assert_eq!(layout.covered_texels(), 256);
        assert_eq!(layout.samples.len(), 256);
        // Round trip: each texel centre's surface point has that centre as its UV.
        for (smp, pos) in layout.samples.iter().zip(&layout.positions) {
            let (x, y) = (smp.texel % 16, smp.texel / 16);
            let uv = Vec2::new((x as f32 + 0.5) / 16.0, (y as f32 + 0.5) / 16.0);
            // The quad maps uv (u, v) to position (u, 0, v).
            assert!(
                (Vec2::new(pos.x, pos.z) - uv).length() < 1e-6,
                "texel {x},{y}: {pos}"
            );
        }
    }

    #[test]
    fn a_layout_moved_by_whole_tiles_wraps_back_exactly() {
        let home = quad(1.0);
        let mut moved = home.clone();
        // Three tiles right and one up (stored v runs down).
        for c in moved.corner_uvs.as_mut().unwrap() {
            for uv in c {
                *uv += Vec2::new(3.0, -1.0);
            }
        }
        let tiles = UvTiles::of(&moved, 16).unwrap();
        assert!(tiles.wrapped());
        assert_eq!(
            tiles.home.keys().copied().collect::<Vec<_>>(),
            [UvTile { u: 3, v: 1 }]
        );
        assert_eq!(UvTile { u: 3, v: 1 }.udim(), Some(1014));
        assert_eq!(UvTile { u: 10, v: 0 }.udim(), None);
        assert_eq!(UvTile { u: 0, v: -1 }.udim(), None);
        let (a, b) = (
            TexelLayout::new(&home, 16, 2).unwrap(),
            TexelLayout::new(&moved, 16, 2).unwrap(),
        );
        assert_eq!(a.samples, b.samples);
        assert_eq!(a.positions, b.positions);
        assert!(!UvTiles::of(&home, 16).unwrap().wrapped());
    }

    #[test]
    fn a_triangle_straddling_tiles_is_baked_in_each_under_only() {
        // The quad spans u in [0.5, 1.5]: half in tile (0, 0), half in tile (1, 0).
        let mut m = quad(1.0);
        for c in m.corner_uvs.as_mut().unwrap() {
            for uv in c {
                uv.x += 0.5;
            }
        }
        let tiles = UvTiles::of(&m, 16).unwrap();
        assert_eq!(tiles.straddling, 2);
        assert_eq!(tiles.overlapped.len(), 2);
        let columns = |tiling| {
            let l = TexelLayout::new_tiled(&m, 16, 1, tiling).unwrap();
            let mut c: Vec<u32> = l.samples.iter().map(|s| s.texel % 16).collect();
            c.sort();
            c.dedup();
            (c, l)
        };
        let (left, l0) = columns(Tiling::Only(UvTile { u: 0, v: 0 }));
        let (right, l1) = columns(Tiling::Only(UvTile { u: 1, v: 0 }));
        assert_eq!(left, (8..16).collect::<Vec<_>>());
        assert_eq!(right, (0..8).collect::<Vec<_>>());
        // The right half's texel at column c is the surface point at u = 1 + (c + 0.5) / 16,
        // i.e. x = u − 0.5 on the quad.
        for (s, p) in l1.samples.iter().zip(&l1.positions) {
            let u = 1.0 + ((s.texel % 16) as f32 + 0.5) / 16.0;
            assert!((p.x - (u - 0.5)).abs() < 1e-6, "{s:?} {p}");
        }
        assert_eq!(l0.samples.len() + l1.samples.len(), 256);
        // Nothing overlaps tile (2, 0).
        let (none, _) = columns(Tiling::Only(UvTile { u: 2, v: 0 }));
        assert!(none.is_empty());
    }

    #[test]
    fn thin_triangles_still_get_texels() {
        // A sliver 0.01 texel wide, far from every texel centre.
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let uv = vec![
            Vec2::new(0.1, 0.1),
            Vec2::new(0.9, 0.1),
            Vec2::new(0.9, 0.1 + 0.01 / 8.0),
        ];
        let m = Mesh::from_parts(p, vec![[0, 1, 2]], None, Some(uv))
            .unwrap()
            .0;
        let layout = TexelLayout::new(&m, 8, 1).unwrap();
        assert!(layout.covered_texels() >= 6, "{}", layout.covered_texels());
        assert!(layout
            .positions
            .iter()
            .all(|p| p.z.abs() < 1e-6 && p.x >= -1e-6 && p.y >= -1e-6 && p.x + p.y <= 1.0 + 1e-5));
    }

    #[test]
    fn supersampling_averages_inside_texels() {
        let m = quad(0.5);
        let layout = TexelLayout::new(&m, 4, 3).unwrap();
        assert_eq!(layout.covered_texels(), 4);
        assert_eq!(layout.samples.len(), 4 * 9);
        let x: Vec<f32> = layout.positions.iter().map(|p| p.x).collect();
        let (values, covered) = layout.resolve(&x);
        assert_eq!(covered.iter().filter(|&&c| c).count(), 4);
        // Texel (0,0) spans u in [0, 0.25]: mean x = 0.125 (positions = uv·2).
        assert!((values[0] - 0.25).abs() < 1e-6, "{}", values[0]);
    }

    #[test]
    fn dilation_fills_the_margin_and_no_further() {
        let n = 16u32;
        let mut values = vec![0.0f32; 256];
        let mut filled = vec![false; 256];
        values[8 * 16 + 8] = 0.5;
        filled[8 * 16 + 8] = true;
        dilate(&mut values, &mut filled, n, 3);
        for y in 0..16i32 {
            for x in 0..16i32 {
                let ring = (x - 8).abs().max((y - 8).abs());
                assert_eq!(filled[(y * 16 + x) as usize], ring <= 3, "{x},{y}");
                if ring <= 3 {
                    assert_eq!(values[(y * 16 + x) as usize], 0.5);
                }
            }
        }
    }

    #[test]
    fn no_uvs_is_an_error_that_suggests_vertices() {
        let m = Mesh::from_parts(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            vec![[0, 1, 2]],
            None,
            None,
        )
        .unwrap()
        .0;
        let e = TexelLayout::new(&m, 8, 1).unwrap_err();
        assert!(e.message.contains("no texture coordinates") && e.message.contains("per vertex"));
    }

    #[test]
    fn denoise_keeps_constants_and_smooths_noise() {
        let m = quad(1.0);
        let layout = TexelLayout::new(&m, 32, 1).unwrap();
        let (pos, covered) = layout.resolve(&layout.positions);
        let (nrm, _) = layout.resolve(&layout.normals);
        let flat = vec![0.7f32; 1024];
        assert!(denoise(&flat, &covered, &pos, &nrm, 32, 2)
            .iter()
            .all(|&v| (v - 0.7).abs() < 1e-6));
        let noisy: Vec<f32> = (0..1024)
            .map(|k| if k % 2 == 0 { 0.6 } else { 0.8 })
            .collect();
        let out = denoise(&noisy, &covered, &pos, &nrm, 32, 2);
        let spread = |v: &[f32]| v.iter().map(|x| (x - 0.7).abs()).sum::<f32>() / v.len() as f32;
        assert!(
            spread(&out) < 0.5 * spread(&noisy),
            "{} vs {}",
            spread(&out),
            spread(&noisy)
        );
    }
}
