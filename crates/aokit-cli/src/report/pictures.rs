//! Pictures of per-vertex results: the values interpolated across each visible triangle, as a
//! renderer shows vertex AO, so per-vertex and per-pixel methods are looked at the same way.

use aokit::mesh::Mesh;
use aokit::raster::gbuffer::{GBuffer, NO_TRIANGLE};
use aokit::raster::Camera;
use glam::Vec3;

/// A camera view of a mesh: at each pixel, the visible triangle's corners and their
/// barycentric weights.
pub struct VertexPicture {
    corners: Vec<Option<([u32; 3], [f32; 3])>>,
}

impl VertexPicture {
    pub fn new(mesh: &Mesh, camera: &Camera, width: u32, height: u32) -> VertexPicture {
        let g = GBuffer::render(mesh, camera, width, height);
        let corners = (0..g.len())
            .map(|i| {
                let t = g.triangle[i];
                (t != NO_TRIANGLE).then(|| {
                    let tri = mesh.triangles[t as usize];
                    let w = barycentric(tri.map(|v| mesh.positions[v as usize]), g.position[i]);
                    (tri, w)
                })
            })
            .collect();
        VertexPicture { corners }
    }

    /// `values` per vertex, interpolated per pixel; 1 (open, white) where nothing is seen.
    pub fn image(&self, values: &[f32]) -> Vec<f32> {
        self.corners
            .iter()
            .map(|c| match c {
                Some((tri, w)) => (0..3).map(|k| w[k] * values[tri[k] as usize]).sum(),
                None => 1.0,
            })
            .collect()
    }

    /// Pixels that see a triangle whose three corners are all `judged`.
    pub fn covered(&self, judged: &[bool]) -> Vec<bool> {
        self.corners
            .iter()
            .map(|c| c.is_some_and(|(tri, _)| tri.iter().all(|&v| judged[v as usize])))
            .collect()
    }
}

/// Barycentric weights of `p` in triangle `v`, clamped to the triangle (a rasterized pixel
/// centre can lie a hair outside the triangle it was assigned).
fn barycentric(v: [Vec3; 3], p: Vec3) -> [f32; 3] {
    let (e0, e1, e2) = (v[1] - v[0], v[2] - v[0], p - v[0]);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (e2.dot(e0), e2.dot(e1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() <= f32::MIN_POSITIVE {
        return [1.0 / 3.0; 3];
    }
    let b = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let c = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0);
    let s = (b + c).max(1.0);
    let (b, c) = (b / s, c / s);
    [1.0 - b - c, b, c]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barycentric_weights_reproduce_the_point() {
        let v = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let w = barycentric(v, Vec3::new(0.25, 0.5, 0.0));
        assert!(
            (w[0] - 0.25).abs() < 1e-6 && (w[1] - 0.25).abs() < 1e-6 && (w[2] - 0.5).abs() < 1e-6
        );
        // Outside: clamped onto the triangle, weights still sum to 1.
        let w = barycentric(v, Vec3::new(1.0, 1.0, 0.0));
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6 && w.iter().all(|&x| x >= 0.0));
    }

    #[test]
    fn a_plane_of_a_linear_field_pictures_it() {
        // A plane whose vertex values are x: every covered pixel shows the surface point's x.
        let plane = aokit::mesh::shapes::plane_grid(Vec3::ZERO, 1.0, 4);
        let values: Vec<f32> = plane.positions.iter().map(|p| (p.x + 1.0) * 0.5).collect();
        let cam = Camera {
            eye: Vec3::new(0.0, 3.0, 0.01),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 40.0,
        };
        let pic = VertexPicture::new(&plane, &cam, 32, 32);
        let g = GBuffer::render(&plane, &cam, 32, 32);
        let img = pic.image(&values);
        let covered = pic.covered(&vec![true; plane.vertex_count()]);
        let mut n = 0;
        for i in 0..img.len() {
            if covered[i] {
                assert!((img[i] - (g.position[i].x + 1.0) * 0.5).abs() < 1e-3);
                n += 1;
            } else {
                assert_eq!(img[i], 1.0);
            }
        }
        assert!(n > 100, "{n} pixels see the plane");
    }
}
