//! The G-buffer (the report's ND-buffer): per pixel of a camera view the surface it sees — world
//! and view-space position, shading and geometric normal, view depth — from a software
//! rasterizer, for the image-space methods.
//!
//! Rasterization decides only *which* triangle a pixel sees: triangles are clipped at a near
//! plane, projected, and their pixel centres depth-tested (interpolating 1/z, ties to the lower
//! triangle index, so the result does not depend on the order work is done in). Attributes are
//! then resolved exactly at the pixel-centre ray ([`Camera::ray`]), with the same rules as the
//! reference's primary rays: the geometric normal faces the camera and the interpolated shading
//! normal is flipped to agree with it. Rows are rasterized in bands, one task per band.
//!
//! View space: x right, y up, z forward (the depth), origin at the eye.

use crate::mesh::Mesh;
use crate::raster::Camera;
use glam::{Vec2, Vec3};
use rayon::prelude::*;

/// Triangle id of a pixel that sees nothing.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Rows per rasterization task.
const BAND: u32 = 16;

/// One camera view's surfaces.
#[derive(Debug, Clone)]
pub struct GBuffer {
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    /// Row-major, row 0 at the top; [`NO_TRIANGLE`] where the pixel sees nothing.
    pub triangle: Vec<u32>,
    pub position: Vec<Vec3>,
    /// Shading normal (unit, facing the camera side of the surface).
    pub normal: Vec<Vec3>,
    pub geometric_normal: Vec<Vec3>,
    pub view_position: Vec<Vec3>,
    pub view_normal: Vec<Vec3>,
}

/// The camera's frame and image-plane scale.
#[derive(Debug, Clone, Copy)]
pub struct View {
    pub eye: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub forward: Vec3,
    /// `tan(fov/2)·aspect` and `tan(fov/2)`: the image plane's half extents at depth 1.
    pub half: Vec2,
    pub width: u32,
    pub height: u32,
}

impl View {
    pub fn new(camera: &Camera, width: u32, height: u32) -> View {
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up).normalize();
        let up = right.cross(forward);
        let half_y = (camera.fov_y_deg.to_radians() * 0.5).tan();
        View {
            eye: camera.eye,
            right,
            up,
            forward,
            half: Vec2::new(half_y * width as f32 / height as f32, half_y),
            width,
            height,
        }
    }

    /// World → view space.
    #[inline]
    pub fn to_view(&self, p: Vec3) -> Vec3 {
        let d = p - self.eye;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// A world direction in view space.
    #[inline]
    pub fn dir_to_view(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// View space → continuous pixel coordinates (pixel `(x, y)` has its centre at
    /// `(x + ½, y + ½)`); only meaningful for `v.z > 0`.
    #[inline]
    pub fn to_pixel(&self, v: Vec3) -> Vec2 {
        let ndc = Vec2::new(v.x, v.y) / (v.z * self.half);
        Vec2::new(
            (ndc.x + 1.0) * 0.5 * self.width as f32,
            (1.0 - ndc.y) * 0.5 * self.height as f32,
        )
    }

    /// The primary ray through the centre of pixel `(x, y)`: [`Camera::ray`] without
    /// recomputing the frame per pixel.
    #[inline]
    pub fn ray(&self, x: u32, y: u32) -> (Vec3, Vec3) {
        let sx = (2.0 * (x as f32 + 0.5) / self.width as f32 - 1.0) * self.half.x;
        let sy = (1.0 - 2.0 * (y as f32 + 0.5) / self.height as f32) * self.half.y;
        (
            self.eye,
            (self.forward + self.right * sx + self.up * sy).normalize(),
        )
    }

    /// The world size of one pixel at view depth `z`.
    #[inline]
    pub fn pixel_size(&self, z: f32) -> f32 {
        2.0 * self.half.y * z / self.height as f32
    }
}

/// A triangle clipped and projected: pixel coordinates, 1/z per corner, and its index.
#[derive(Clone, Copy)]
struct ScreenTriangle {
    p: [Vec2; 3],
    inv_z: [f32; 3],
    id: u32,
}

impl GBuffer {
    /// Rasterizes `mesh` seen by `camera` into a `width × height` G-buffer.
    pub fn render(mesh: &Mesh, camera: &Camera, width: u32, height: u32) -> GBuffer {
        Self::render_layers(mesh, camera, width, height, 1)
            .pop()
            .expect("one layer")
    }

    /// Depth peeling (the report's §4.1.2): `layers` G-buffers, the first the nearest surface
    /// at each pixel, each next one the nearest surface lying at least [`PEEL_GAP`] (relative
    /// depth) behind the previous layer's; a pixel with no surface left is uncovered. The
    /// projection and binning are done once for every layer.
    pub fn render_layers(
        mesh: &Mesh,
        camera: &Camera,
        width: u32,
        height: u32,
        layers: u32,
    ) -> Vec<GBuffer> {
        let view = View::new(camera, width, height);
        let vpos: Vec<Vec3> = mesh
            .positions
            .par_iter()
            .map(|&p| view.to_view(p))
            .collect();
        let (lo, hi) = mesh.bounds();
        let scale = (hi - lo)
            .length()
            .max((camera.target - camera.eye).length());
        let near = 1e-5 * scale.max(f32::MIN_POSITIVE);
        let screen: Vec<ScreenTriangle> = mesh
            .triangles
            .par_chunks(4096)
            .enumerate()
            .flat_map_iter(|(c, ts)| {
                let mut out = Vec::with_capacity(ts.len());
                for (k, t) in ts.iter().enumerate() {
                    let id = (c * 4096 + k) as u32;
                    clip_and_project(&view, t.map(|i| vpos[i as usize]), near, id, &mut out);
                }
                out
            })
            .collect();
        let bands = height.div_ceil(BAND) as usize;
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (k, s) in screen.iter().enumerate() {
            let y0 = s.p.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
            let y1 = s.p.iter().map(|p| p.y).fold(f32::NEG_INFINITY, f32::max);
            if y1 < 0.0 || y0 > height as f32 {
                continue;
            }
            let b0 = ((y0.max(0.0) as u32) / BAND) as usize;
            let b1 = (((y1.min(height as f32 - 1.0)).max(0.0) as u32) / BAND) as usize;
            for bin in &mut bins[b0..=b1.min(bands - 1)] {
                bin.push(k as u32);
            }
        }
        let mut out = Vec::with_capacity(layers.max(1) as usize);
        let mut limit: Option<Vec<f32>> = None;
        for _ in 0..layers.max(1) {
            let (ids, depth): (Vec<u32>, Vec<f32>) = bins
                .par_iter()
                .enumerate()
                .flat_map_iter(|(b, bin)| {
                    let row0 = b as u32 * BAND;
                    let rows = BAND.min(height - row0);
                    let span = (row0 * width) as usize..((row0 + rows) * width) as usize;
                    let behind = limit.as_ref().map(|l| &l[span]);
                    let mut depth = vec![f32::NEG_INFINITY; (rows * width) as usize];
                    let mut id = vec![NO_TRIANGLE; (rows * width) as usize];
                    for &k in bin {
                        let s = &screen[k as usize];
                        raster_band(s, row0, rows, width, behind, &mut depth, &mut id);
                    }
                    id.into_iter().zip(depth)
                })
                .unzip();
            out.push(resolve(mesh, camera, &view, ids));
            limit = Some(depth);
        }
        out
    }

    pub fn len(&self) -> usize {
        self.triangle.len()
    }

    pub fn is_empty(&self) -> bool {
        self.triangle.is_empty()
    }

    /// Whether pixel `i` sees a surface.
    #[inline]
    pub fn covered(&self, i: usize) -> bool {
        self.triangle[i] != NO_TRIANGLE
    }

    pub fn view(&self) -> View {
        View::new(&self.camera, self.width, self.height)
    }
}

/// Clips a view-space triangle at `z = near` and appends its projected pieces.
fn clip_and_project(view: &View, v: [Vec3; 3], near: f32, id: u32, out: &mut Vec<ScreenTriangle>) {
    let inside = v.map(|p| p.z >= near);
    if !inside.iter().any(|&i| i) {
        return;
    }
    let mut poly: Vec<Vec3> = Vec::with_capacity(4);
    if inside.iter().all(|&i| i) {
        poly.extend(v);
    } else {
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            if inside[k] {
                poly.push(a);
            }
            if inside[k] != inside[(k + 1) % 3] {
                let t = (near - a.z) / (b.z - a.z);
                poly.push(a + (b - a) * t);
            }
        }
    }
    let projected: Vec<(Vec2, f32)> = poly
        .iter()
        .map(|&p| (view.to_pixel(p), 1.0 / p.z))
        .collect();
    for k in 1..projected.len() - 1 {
        let tri = [projected[0], projected[k], projected[k + 1]];
        out.push(ScreenTriangle {
            p: tri.map(|t| t.0),
            inv_z: tri.map(|t| t.1),
            id,
        });
    }
}

/// Relative depth by which a peeled layer's surface lies behind the previous layer's: what tells
/// another surface from the same one seen again.
pub const PEEL_GAP: f32 = 1e-4;

/// Depth-tests one triangle's pixel centres within rows `row0 .. row0 + rows`; with `behind`
/// (the previous layer's `1/z` per pixel of the band), only points at least [`PEEL_GAP`] farther.
fn raster_band(
    s: &ScreenTriangle,
    row0: u32,
    rows: u32,
    width: u32,
    behind: Option<&[f32]>,
    depth: &mut [f32],
    id: &mut [u32],
) {
    super::scan_triangle(
        s.p,
        1e-12,
        width,
        row0..row0 + rows,
        |x, y, [w0, w1, w2]| {
            let z = w0 * s.inv_z[0] + w1 * s.inv_z[1] + w2 * s.inv_z[2];
            let k = ((y - row0) * width + x) as usize;
            // `1/z` shrinks with distance: farther than the previous layer by the gap.
            if behind.is_some_and(|b| z >= b[k] * (1.0 - PEEL_GAP)) {
                return;
            }
            if z > depth[k] || (z == depth[k] && s.id < id[k]) {
                depth[k] = z;
                id[k] = s.id;
            }
        },
    );
}

/// Exact attributes at each pixel-centre ray on the triangle the rasterizer chose.
fn resolve(mesh: &Mesh, camera: &Camera, view: &View, ids: Vec<u32>) -> GBuffer {
    let (width, height) = (view.width, view.height);
    let attrs: Vec<(Vec3, Vec3, Vec3)> = ids
        .par_iter()
        .enumerate()
        .map(|(i, &t)| {
            if t == NO_TRIANGLE {
                return (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
            }
            let (x, y) = ((i as u32) % width, (i as u32) / width);
            let (o, d) = view.ray(x, y);
            let tri = mesh.triangles[t as usize];
            let [pa, pb, pc] = tri.map(|k| mesh.positions[k as usize]);
            // The ray's barycentrics on the triangle's plane (Möller–Trumbore, unbounded: the
            // rasterizer already decided the pixel belongs to this triangle).
            let (e1, e2) = (pb - pa, pc - pa);
            let pv = d.cross(e2);
            let det = e1.dot(pv);
            let (u, v) = if det.abs() > 0.0 {
                let tv = o - pa;
                let qv = tv.cross(e1);
                (tv.dot(pv) / det, d.dot(qv) / det)
            } else {
                (1.0 / 3.0, 1.0 / 3.0)
            };
            let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0 - u.clamp(0.0, 1.0)));
            surface_point(mesh, tri, u, v, d)
        })
        .collect();
    // Each array in its own parallel pass: serial splitting cost more than the intersections.
    let position: Vec<Vec3> = attrs.par_iter().map(|a| a.0).collect();
    let geometric_normal: Vec<Vec3> = attrs.par_iter().map(|a| a.1).collect();
    let normal: Vec<Vec3> = attrs.par_iter().map(|a| a.2).collect();
    let view_position = position
        .par_iter()
        .zip(&ids)
        .map(|(&p, &t)| {
            if t == NO_TRIANGLE {
                Vec3::ZERO
            } else {
                view.to_view(p)
            }
        })
        .collect();
    let view_normal = normal.par_iter().map(|&n| view.dir_to_view(n)).collect();
    GBuffer {
        width,
        height,
        camera: *camera,
        triangle: ids,
        position,
        normal,
        geometric_normal,
        view_position,
        view_normal,
    }
}

/// The search radius of a screen-space method: `max_distance`, or where that is unbounded a
/// tenth of the bounding-box diagonal (a screen-space search needs a radius).
pub fn screen_radius_default(max_distance: f32, mesh: &Mesh) -> f32 {
    if max_distance.is_finite() {
        max_distance
    } else {
        let (lo, hi) = mesh.bounds();
        ((hi - lo).length() * 0.1).max(f32::MIN_POSITIVE)
    }
}

/// The point at barycentrics (`u`, `v`) of triangle `tri` seen along `dir`: its position, its
/// geometric normal facing against `dir`, and the interpolated shading normal flipped to the
/// geometric normal's side — the rule the reference's primary rays follow too.
pub fn surface_point(mesh: &Mesh, tri: [u32; 3], u: f32, v: f32, dir: Vec3) -> (Vec3, Vec3, Vec3) {
    let [a, b, c] = tri.map(|k| k as usize);
    let (pa, pb, pc) = (mesh.positions[a], mesh.positions[b], mesh.positions[c]);
    let w = 1.0 - u - v;
    let p = pa * w + pb * u + pc * v;
    let mut ng = (pb - pa).cross(pc - pa).normalize_or_zero();
    if ng.dot(dir) > 0.0 {
        ng = -ng;
    }
    let ns = mesh.normals[a] * w + mesh.normals[b] * u + mesh.normals[c] * v;
    let mut ns = ns.try_normalize().unwrap_or(ng);
    if ns.dot(ng) < 0.0 {
        ns = -ns;
    }
    (p, ng, ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::{plane_grid, uv_sphere};
    use crate::raytrace::Bvh;

    /// Peeling a sphere over a plane: layer 0 is the sphere's front, layer 1 its back, layer 2
    /// the plane behind it; where the plane is seen directly, layer 1 has nothing left.
    #[test]
    fn depth_peeling_finds_the_surfaces_behind() {
        let mut mesh = plane_grid(Vec3::new(0.0, 0.0, -2.0), 4.0, 8);
        mesh.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        // Turn the plane to face +z, behind the sphere.
        for p in &mut mesh.positions {
            *p = Vec3::new(p.x, p.z + 2.0, -2.0);
        }
        mesh.append(&uv_sphere(Vec3::ZERO, 0.5, 24, 48));
        let camera = Camera {
            eye: Vec3::new(0.0, 0.0, 3.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 40.0,
        };
        let layers = GBuffer::render_layers(&mesh, &camera, 64, 64, 3);
        assert_eq!(layers.len(), 3);
        let plane_tris = 8 * 8 * 2;
        let centre = 32 * 64 + 32;
        let z = |l: usize, i: usize| layers[l].position[i].z;
        assert!(
            (z(0, centre) - 0.5).abs() < 0.01,
            "front of the sphere: {}",
            z(0, centre)
        );
        assert!(
            (z(1, centre) + 0.5).abs() < 0.01,
            "back of the sphere: {}",
            z(1, centre)
        );
        assert!(
            (z(2, centre) + 2.0).abs() < 1e-3,
            "the plane: {}",
            z(2, centre)
        );
        assert!((layers[2].triangle[centre] as usize) < plane_tris);
        // A corner pixel sees the plane first and nothing behind it.
        assert!(layers[0].covered(0) && (layers[0].triangle[0] as usize) < plane_tris);
        assert!(!layers[1].covered(0));
        // One layer is the plain render.
        let one = GBuffer::render(&mesh, &camera, 64, 64);
        assert_eq!(one.triangle, layers[0].triangle);
    }

    /// The rasterizer sees what pixel-centre rays hit, on a sphere over a plane (curved
    /// silhouettes, an occluded region behind the sphere, a plane cut by the near plane).
    #[test]
    fn coverage_and_attributes_match_ray_casting() {
        let mut mesh = plane_grid(Vec3::ZERO, 4.0, 8);
        mesh.append(&uv_sphere(Vec3::new(0.0, 0.6, 0.0), 0.5, 24, 48));
        let camera = Camera {
            eye: Vec3::new(0.3, 1.0, 2.5),
            target: Vec3::new(0.0, 0.3, 0.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
        };
        let (w, h) = (96, 64);
        let g = GBuffer::render(&mesh, &camera, w, h);
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let mut differ = 0;
        for i in 0..(w * h) as usize {
            let (o, d) = camera.ray(i as u32 % w, i as u32 / w, w, h);
            let hit = bvh.closest_hit(o, d, 0.0, f32::INFINITY);
            match hit {
                None => differ += g.covered(i) as usize,
                Some(hit) => {
                    if !g.covered(i) {
                        differ += 1;
                    } else if g.triangle[i] != hit.triangle {
                        // Pixels on a shared edge may go either way; the point must agree.
                        let p = o + d * hit.t;
                        if p.distance(g.position[i]) > 1e-3 {
                            differ += 1;
                        }
                    } else {
                        assert!((o + d * hit.t).distance(g.position[i]) < 1e-4);
                        assert!(
                            (g.view_position[i].z - hit.t * d.dot(g.view().forward)).abs() < 1e-3
                        );
                    }
                }
            }
        }
        assert!(differ <= 3, "{differ} pixels differ from ray casting");
        // Thread count does not matter.
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| GBuffer::render(&mesh, &camera, w, h));
        assert_eq!(one.triangle, g.triangle);
        // Projection round trip.
        let v = g.view();
        for i in [1000usize, 3000, 5000] {
            if g.covered(i) {
                let px = v.to_pixel(g.view_position[i]);
                let want = Vec2::new((i as u32 % w) as f32 + 0.5, (i as u32 / w) as f32 + 0.5);
                assert!(px.distance(want) < 1e-2, "{px} vs {want}");
            }
        }
    }
}
