//! Orthographic depth maps: the scene seen along one direction, keeping per texel the surface
//! nearest to the viewer (a shadow map for a directional light).

use glam::{Vec2, Vec3};

/// A square orthographic depth map looking along `-dir` (from far out in direction `dir`).
#[derive(Debug, Clone)]
pub struct DepthMap {
    pub resolution: u32,
    /// Map axes (orthonormal, perpendicular to `dir`) and the view direction itself.
    pub u: Vec3,
    pub v: Vec3,
    pub dir: Vec3,
    /// The centre of the sphere the map covers: coordinates and heights are taken relative to
    /// it, so that a scene far from the origin keeps float32's precision (its points minus the
    /// centre round exactly, where dot products of absolute positions at 1e6 err by 0.1).
    pub centre: Vec3,
    /// Lower corner of the map in (u, v) relative to the centre, and the size of one texel, in
    /// scene units.
    pub origin: Vec2,
    pub texel: f32,
    /// Height along `dir`, relative to the centre, of the nearest surface per texel (`-inf`
    /// where empty); [`DepthMap::height`] gives a point's on the same scale.
    pub depth: Vec<f32>,
}

impl DepthMap {
    /// An empty map of `resolution²` texels covering the sphere (`centre`, `radius`) seen along
    /// `dir`.
    pub fn new(resolution: u32, dir: Vec3, centre: Vec3, radius: f32) -> DepthMap {
        let (u, v) = crate::sampling::orthonormal_basis(dir);
        let texel = 2.0 * radius.max(f32::MIN_POSITIVE) / resolution as f32;
        DepthMap {
            resolution,
            u,
            v,
            dir,
            centre,
            origin: Vec2::splat(-radius),
            texel,
            depth: vec![f32::NEG_INFINITY; (resolution * resolution) as usize],
        }
    }

    /// Re-aims the map at a new direction, clearing it, without reallocating.
    pub fn reset(&mut self, dir: Vec3, centre: Vec3, radius: f32) {
        let (u, v) = crate::sampling::orthonormal_basis(dir);
        self.u = u;
        self.v = v;
        self.dir = dir;
        self.texel = 2.0 * radius.max(f32::MIN_POSITIVE) / self.resolution as f32;
        self.centre = centre;
        self.origin = Vec2::splat(-radius);
        self.depth.iter_mut().for_each(|d| *d = f32::NEG_INFINITY);
    }

    /// Map coordinates (in texels) and height of a point.
    #[inline]
    pub fn project(&self, p: Vec3) -> (Vec2, f32) {
        let d = p - self.centre;
        (
            Vec2::new(d.dot(self.u) - self.origin.x, d.dot(self.v) - self.origin.y) / self.texel,
            d.dot(self.dir),
        )
    }

    /// A point's height along the map's direction, on the scale of [`DepthMap::depth`].
    #[inline]
    pub fn height(&self, p: Vec3) -> f32 {
        (p - self.centre).dot(self.dir)
    }

    /// Rasterizes triangles (texel centres inside the triangle, edges inclusive), keeping the
    /// greatest height per texel. `scratch` holds the projected vertices between calls.
    pub fn rasterize(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        scratch: &mut Vec<(Vec2, f32)>,
    ) {
        // Project each vertex once: a vertex is shared by about six triangles.
        scratch.clear();
        scratch.extend(positions.iter().map(|&p| self.project(p)));
        let n = self.resolution;
        for t in triangles {
            let [(a, za), (b, zb), (c, zc)] = t.map(|i| scratch[i as usize]);
            let depth = &mut self.depth;
            // A triangle seen edge-on covers no texel centre.
            super::scan_triangle([a, b, c], 1e-20, n, 0..n, |x, y, [w0, w1, w2]| {
                let z = w0 * za + w1 * zb + w2 * zc;
                let k = (y * n + x) as usize;
                if z > depth[k] {
                    depth[k] = z;
                }
            });
        }
    }

    /// Height of the nearest surface at the texel under `p`, or `-inf` outside the map.
    #[inline]
    pub fn nearest_height(&self, p: Vec3) -> f32 {
        let (q, _) = self.project(p);
        let (x, y) = (q.x.floor() as i64, q.y.floor() as i64);
        let n = self.resolution as i64;
        if x < 0 || y < 0 || x >= n || y >= n {
            return f32::NEG_INFINITY;
        }
        self.depth[(y * n + x) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_seen_from_above_fills_its_texels_at_its_height() {
        let p = [
            Vec3::new(-1.0, 0.5, -1.0),
            Vec3::new(1.0, 0.5, -1.0),
            Vec3::new(1.0, 0.5, 1.0),
            Vec3::new(-1.0, 0.5, 1.0),
        ];
        let mut map = DepthMap::new(64, Vec3::Y, Vec3::ZERO, 2.0);
        map.rasterize(&p, &[[0, 2, 1], [0, 3, 2]], &mut Vec::new());
        let filled = map.depth.iter().filter(|d| d.is_finite()).count();
        // The square spans half the map's side: a quarter of its texels, 32² = 1024.
        assert_eq!(filled, 1024);
        assert!(map
            .depth
            .iter()
            .filter(|d| d.is_finite())
            .all(|&d| (d - 0.5).abs() < 1e-6));
        assert_eq!(map.nearest_height(Vec3::new(0.3, -4.0, 0.2)), 0.5);
        assert_eq!(
            map.nearest_height(Vec3::new(1.8, 0.0, 0.0)),
            f32::NEG_INFINITY
        );
    }
}
