//! The light sphere: per-vertex visibility from depth maps rendered along many directions.
//!
//! This work is based on: M. Sattler, R. Sarlette, G. Zachmann & R. Klein, "Hardware-accelerated
//! ambient occlusion computation", VMV 2004 (the report's §3.3), in the depth-map form MeshLab's
//! ambient-occlusion filter uses.
//!
//! Directions `l_j`: the vertices of an octahedron subdivided `level` times (6, 18, 66, 258,
//! 1026, … directions), each weighted by its solid angle `w_j` — a third of the spherical area of
//! the subdivided faces around it, so `Σ w_j = 4π` exactly (ERRATA: the directions are not equal
//! in solid angle). Per direction an orthographic depth map of the whole scene (`resolution²`,
//! covering its bounding sphere) gives `V_ij`: vertex i sees direction j when no surface lies
//! above it in the map, up to a bias. Eq. 13 with the ERRATA's indices and normalization:
//! `visibility_i = 1/π · Σ_j w_j · V_ij · max(0, n_i·l_j)`.
//!
//! Bias against acne: a vertex is lit when its height along `l_j` is within
//! `bias · texel · (1 + tan θ)` of the map's nearest surface (θ the angle between `n_i` and
//! `l_j`; the tangent is capped at 10): a constant texel-sized offset plus a slope-scaled one.
//!
//! Deviations: occlusion queries of 2004 are replaced by depth maps (as MeshLab does); the
//! `max_distance` of eq. 1 cannot be honoured by a depth map, which keeps only the surface
//! nearest the light, so the method is unbounded (it declares no `max_distance`). Vertices that
//! no face uses get 1.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, ParamSpec, Params, Progress, ReceiverKind, Receivers,
};
use crate::raster::DepthMap;
use crate::scene::Scene;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;

const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        name: "level",
        default: "3",
        help: "octahedron subdivisions: 0..=6 give 6, 18, 66, 258, 1026, 4098, 16386 directions",
    },
    ParamSpec {
        name: "resolution",
        default: "512",
        help: "depth-map side in texels (MeshLab's default 512)",
    },
    ParamSpec {
        name: "bias",
        default: "1.5",
        help: "depth bias in texels (plus the slope-scaled part)",
    },
];

pub static INFO: MethodInfo = MethodInfo {
    name: "lightsphere",
    title: "Light sphere: depth maps from many directions (Sattler et al.)",
    paper: "Sattler, Sarlette, Zachmann & Klein 2004, VMV (report §3.3)",
    receivers: &[ReceiverKind::Vertices],
    params: PARAMS,
};

/// Directions of an octahedron subdivided `level` times, with their solid angles (sum 4π).
pub fn octahedron_directions(level: u32) -> (Vec<Vec3>, Vec<f32>) {
    let mut verts = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    for _ in 0..level {
        let mut mid: std::collections::HashMap<(usize, usize), usize> =
            std::collections::HashMap::new();
        let mut midpoint = |a: usize, b: usize, verts: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push((verts[a] + verts[b]).normalize());
                verts.len() - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let (ab, bc, ca) = (
                midpoint(a, b, &mut verts),
                midpoint(b, c, &mut verts),
                midpoint(c, a, &mut verts),
            );
            next.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        faces = next;
    }
    let mut weights = vec![0f64; verts.len()];
    for f in &faces {
        let [a, b, c] = f.map(|i| verts[i].as_dvec3());
        // Van Oosterom & Strackee: tan(Ω/2) = |a·(b×c)| / (1 + a·b + b·c + c·a).
        let omega = 2.0
            * a.dot(b.cross(c))
                .abs()
                .atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a));
        for &i in f {
            weights[i] += omega / 3.0;
        }
    }
    (verts, weights.into_iter().map(|w| w as f32).collect())
}

/// The light-sphere method.
pub struct LightSphereAo {
    pub level: u32,
    pub resolution: u32,
    pub bias: f32,
    mesh: Option<Mesh>,
}

impl LightSphereAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        let level = p.get_u64("level", PARAMS)?;
        let resolution = p.get_u64("resolution", PARAMS)?;
        let bias = p.get_f32("bias", PARAMS)?;
        if level > 6 {
            return Err(Error::parameter(format!(
                "level must be in 0..=6, got {level}"
            )));
        }
        if !(16..=8192).contains(&resolution) {
            return Err(Error::parameter(format!(
                "resolution must be in 16..=8192, got {resolution}"
            )));
        }
        if bias.is_nan() || bias < 0.0 || !bias.is_finite() {
            return Err(Error::parameter(
                "bias must be a finite non-negative number",
            ));
        }
        Ok(LightSphereAo {
            level: level as u32,
            resolution: resolution as u32,
            bias,
            mesh: None,
        })
    }
}

/// Directions handed to one task: each task owns one depth map and sums its directions in
/// order, and the tasks' sums are added in order, so results do not depend on thread count.
const DIRECTIONS_PER_TASK: usize = 8;

impl AoMethod for LightSphereAo {
    fn info(&self) -> &MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("level".into(), self.level.to_string()),
            ("resolution".into(), self.resolution.to_string()),
            ("bias".into(), self.bias.to_string()),
        ])
    }

    fn prepare(&mut self, scene: &Scene) -> Result<()> {
        // Nothing is precomputed (§3.3): the depth maps are rendered at evaluation.
        self.mesh = Some(scene.world_mesh());
        Ok(())
    }

    fn memory_bytes(&self) -> usize {
        0
    }

    fn evaluate(&self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        if !matches!(receivers, Receivers::Vertices) {
            return Err(Error::parameter("lightsphere: only vertex receivers"));
        }
        let mesh = self
            .mesh
            .as_ref()
            .ok_or_else(|| Error::parameter("lightsphere: evaluate() before prepare()"))?;
        let (dirs, weights) = octahedron_directions(self.level);
        let (lo, hi) = mesh.bounds();
        let centre = (lo + hi) * 0.5;
        let radius = (hi - lo).length() * 0.5 * 1.01;
        let n = mesh.vertex_count();
        let chunks: Vec<Vec<f32>> = dirs
            .par_chunks(DIRECTIONS_PER_TASK)
            .zip(weights.par_chunks(DIRECTIONS_PER_TASK))
            .map(|(ds, ws)| {
                let mut sum = vec![0f32; n];
                let mut map = DepthMap::new(self.resolution, ds[0], centre, radius);
                let mut projected = Vec::with_capacity(n);
                for (&l, &w) in ds.iter().zip(ws) {
                    map.reset(l, centre, radius);
                    map.rasterize(&mesh.positions, &mesh.triangles, &mut projected);
                    for ((s, &p), &nrm) in sum.iter_mut().zip(&mesh.positions).zip(&mesh.normals) {
                        let c = nrm.dot(l);
                        if c <= 0.0 {
                            continue;
                        }
                        let tan = ((1.0 - c * c).max(0.0).sqrt() / c).min(10.0);
                        let slack = self.bias * map.texel * (1.0 + tan);
                        if p.dot(l) + slack >= map.nearest_height(p) {
                            *s += w * c;
                        }
                    }
                }
                progress(0);
                sum
            })
            .collect();
        let mut visibility = vec![0f32; n];
        for c in &chunks {
            for (v, s) in visibility.iter_mut().zip(c) {
                *v += *s;
            }
        }
        for (v, nrm) in visibility.iter_mut().zip(&mesh.normals) {
            *v = if *nrm == Vec3::ZERO {
                1.0
            } else {
                (*v / std::f32::consts::PI).clamp(0.0, 1.0)
            };
        }
        progress(n as u64);
        Ok(AoOutput {
            visibility,
            std_error: None,
            bent_normals: None,
            covered: None,
            rays: 0,
            sh_transfer: None,
            radiance: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_counts_and_weights() {
        for (level, count) in [(0, 6), (1, 18), (2, 66), (3, 258), (4, 1026)] {
            let (d, w) = octahedron_directions(level);
            assert_eq!(d.len(), count);
            let total: f32 = w.iter().sum();
            assert!(
                (total - 4.0 * std::f32::consts::PI).abs() < 1e-3,
                "level {level}: Σw = {total}"
            );
            assert!(d.iter().all(|v| (v.length() - 1.0).abs() < 1e-5));
        }
        // The weighted cosine lobe integrates to π, which makes an open vertex exactly 1.
        let (d, w) = octahedron_directions(4);
        let lobe: f32 = d.iter().zip(&w).map(|(l, &w)| w * l.z.max(0.0)).sum();
        assert!((lobe - std::f32::consts::PI).abs() < 0.01, "{lobe}");
    }
}
