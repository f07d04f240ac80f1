//! A scene: meshes placed by rigid (affine) transforms.
//!
//! OBJ and PLY files give one instance with the identity transform. A glTF file gives one
//! instance per mesh primitive reached from the default scene's nodes, with the node's world
//! transform. Per-vertex results for a scene are the instances' vertices concatenated in order.

use crate::mesh::{Mesh, MeshStats};
use glam::{Affine3A, Mat3, Vec3};

/// One mesh placed in the scene.
#[derive(Debug, Clone)]
pub struct Instance {
    pub name: String,
    pub mesh: Mesh,
    pub transform: Affine3A,
    /// Whether the instance casts occlusion on *other* instances (inter-object AO). A receiver
    /// only, such as a ground plane that objects stand on, sets it false; it still counts for
    /// plain eq. 1 AO (`occluders=all`).
    pub occluder: bool,
    /// Whether the instance's own AO is wanted. An occluder only (`receiver: false`: a wall
    /// behind the asset, a prop that shadows it) still occludes; vertex and texture bakes write
    /// visibility 1 for it and comparisons leave its vertices out.
    pub receiver: bool,
    /// Files of precomputed occluder data for this mesh (`aokit precompute`), which the
    /// object-space methods load instead of precomputing when the parameters match.
    pub precomputed: Vec<std::path::PathBuf>,
}

/// Meshes with their transforms, plus what loading them found.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    pub instances: Vec<Instance>,
    pub stats: MeshStats,
    /// The up axis the file declares (a scene file's `"up"`; glTF is +Y by definition), `None`
    /// where the format has no convention (OBJ, PLY). Cameras frame the scene with it.
    pub up: Option<Vec3>,
}

impl Scene {
    /// A scene holding one mesh at the origin.
    pub fn from_mesh(mesh: Mesh, stats: MeshStats) -> Self {
        Scene {
            instances: vec![Instance {
                name: "mesh".into(),
                mesh,
                transform: Affine3A::IDENTITY,
                occluder: true,
                receiver: true,
                precomputed: Vec::new(),
            }],
            stats,
            up: None,
        }
    }

    /// A scene of several meshes, each at the origin, named `mesh0`, `mesh1`, ….
    pub fn from_meshes(meshes: Vec<Mesh>) -> Self {
        Scene {
            instances: meshes
                .into_iter()
                .enumerate()
                .map(|(i, mesh)| Instance {
                    name: format!("mesh{i}"),
                    mesh,
                    transform: Affine3A::IDENTITY,
                    occluder: true,
                    receiver: true,
                    precomputed: Vec::new(),
                })
                .collect(),
            stats: MeshStats::default(),
            up: None,
        }
    }

    /// Per world-mesh vertex (instances' vertices in order): whether its instance receives.
    pub fn receiving_vertices(&self) -> Vec<bool> {
        self.instances
            .iter()
            .flat_map(|i| std::iter::repeat_n(i.receiver, i.mesh.vertex_count()))
            .collect()
    }

    /// Per world-mesh triangle: whether its instance receives.
    pub fn receiving_triangles(&self) -> Vec<bool> {
        self.instances
            .iter()
            .flat_map(|i| std::iter::repeat_n(i.receiver, i.mesh.triangles.len()))
            .collect()
    }

    /// Checks that every instance's world-space positions are finite and within
    /// [`crate::mesh::MAX_COORDINATE`], and that the scene has at most
    /// [`crate::raytrace::MAX_TRIANGLES`] triangles: what the BVH and every method assume
    /// ([`crate::mesh::check_placed`], eight points per instance).
    pub fn check_world(&self) -> crate::Result<()> {
        let triangles = self.triangle_count();
        if triangles > crate::raytrace::MAX_TRIANGLES {
            return Err(crate::Error::format(format!(
                "{triangles} triangles in the scene: aokit handles at most {}",
                crate::raytrace::MAX_TRIANGLES
            )));
        }
        for inst in &self.instances {
            crate::mesh::check_placed(&inst.mesh, &inst.transform).map_err(|_| {
                crate::Error::format(format!(
                    "object '{}' reaches coordinates beyond ±1e9 or not finite once placed in the scene",
                    inst.name
                ))
            })?;
        }
        Ok(())
    }

    pub fn vertex_count(&self) -> usize {
        self.instances.iter().map(|i| i.mesh.vertex_count()).sum()
    }

    pub fn triangle_count(&self) -> usize {
        self.instances.iter().map(|i| i.mesh.triangles.len()).sum()
    }

    /// The instance of each vertex and each triangle of [`Scene::world_mesh`], in its order:
    /// what inter-object methods and the reference's `occluders=others` tell objects apart by.
    pub fn object_ids(&self) -> (Vec<u32>, Vec<u32>) {
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for (k, inst) in self.instances.iter().enumerate() {
            vertices.extend(std::iter::repeat_n(k as u32, inst.mesh.vertex_count()));
            triangles.extend(std::iter::repeat_n(k as u32, inst.mesh.triangles.len()));
        }
        (vertices, triangles)
    }

    /// All instances transformed to world space and concatenated into one mesh.
    /// Normals use the inverse transpose, so non-uniform scales keep them perpendicular.
    pub fn world_mesh(&self) -> Mesh {
        let mut out = Mesh::default();
        for inst in &self.instances {
            if inst.transform == Affine3A::IDENTITY {
                out.append(&inst.mesh);
                continue;
            }
            let normal_matrix = Mat3::from(inst.transform.matrix3).inverse().transpose();
            // A mirroring transform flips the winding; normals stay correct through the matrix.
            let m = Mesh {
                positions: inst
                    .mesh
                    .positions
                    .iter()
                    .map(|&p| inst.transform.transform_point3(p))
                    .collect(),
                normals: inst
                    .mesh
                    .normals
                    .iter()
                    .map(|&n| {
                        if n == Vec3::ZERO {
                            n
                        } else {
                            (normal_matrix * n).normalize_or_zero()
                        }
                    })
                    .collect(),
                triangles: inst.mesh.triangles.clone(),
                corner_uvs: inst.mesh.corner_uvs.clone(),
            };
            out.append(&m);
        }
        out
    }
}
