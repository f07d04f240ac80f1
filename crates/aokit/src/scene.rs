//! A scene: meshes placed by rigid (affine) transforms.
//!
//! OBJ and PLY files give one instance with the identity transform. A glTF file gives one
//! instance per mesh primitive reached from the default scene's nodes, with the node's world
//! transform. Per-vertex results for a scene are the instances' vertices concatenated in order.

use crate::mesh::{Mesh, MeshStats};
use crate::raytrace::Bvh;
use glam::{Affine3A, Mat3, Vec3};
use std::sync::{Arc, OnceLock};

/// One mesh placed in the scene.
#[derive(Debug, Clone)]
pub struct Instance {
    pub name: String,
    /// Shared, so that a scene of one untransformed instance uses it as its world mesh
    /// instead of a copy (on a 10M-triangle mesh the copy was 240 MB).
    pub mesh: Arc<Mesh>,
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
///
/// The world mesh and its BVH are built once, when first asked for, and shared by every
/// method prepared for the scene (and by clones of it); changing the instances
/// ([`Scene::instances_mut`]) drops them.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    instances: Vec<Instance>,
    pub stats: MeshStats,
    /// The up axis the file declares (a scene file's `"up"`; glTF is +Y by definition), `None`
    /// where the format has no convention (OBJ, PLY). Cameras frame the scene with it.
    pub up: Option<Vec3>,
    shared: Shared,
}

/// What every method prepared for a scene reads, built at most once, with the seconds each
/// build took (so that timings can charge every method that uses it the full cost).
#[derive(Clone, Default)]
struct Shared {
    world: OnceLock<(Arc<Mesh>, f64)>,
    bvh: OnceLock<(Arc<Bvh>, f64)>,
}

/// Which of a scene's shared structures a prepared method reads
/// ([`crate::method::PreparedAo::shared_use`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedUse {
    pub world: bool,
    pub bvh: bool,
}

fn timed<T>(build: impl FnOnce() -> T) -> (T, f64) {
    let t = std::time::Instant::now();
    let value = build();
    (value, t.elapsed().as_secs_f64())
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shared")
            .field("world", &self.world.get().is_some())
            .field("bvh", &self.bvh.get().is_some())
            .finish()
    }
}

impl Scene {
    /// A scene of `instances`.
    pub fn new(instances: Vec<Instance>, stats: MeshStats, up: Option<Vec3>) -> Self {
        Scene {
            instances,
            stats,
            up,
            shared: Shared::default(),
        }
    }

    /// The placed meshes, in order.
    pub fn instances(&self) -> &[Instance] {
        &self.instances
    }

    /// The placed meshes, to change; the shared world mesh and BVH are dropped.
    pub fn instances_mut(&mut self) -> &mut Vec<Instance> {
        self.shared = Shared::default();
        &mut self.instances
    }

    /// The instances transformed to world space and concatenated ([`Scene::world_mesh`]),
    /// built once and shared.
    pub fn world(&self) -> &Arc<Mesh> {
        &self
            .shared
            .world
            .get_or_init(|| timed(|| self.build_world()))
            .0
    }

    /// The BVH of [`Scene::world`], built once and shared.
    pub fn bvh(&self) -> &Arc<Bvh> {
        &self
            .shared
            .bvh
            .get_or_init(|| {
                let mesh = self.world();
                timed(|| Arc::new(Bvh::new(&mesh.positions, &mesh.triangles)))
            })
            .0
    }

    /// Which shared structures are built so far.
    pub fn shared_built(&self) -> SharedUse {
        SharedUse {
            world: self.shared.world.get().is_some(),
            bvh: self.shared.bvh.get().is_some(),
        }
    }

    /// The seconds the builds of the structures in `used` (those built) took: the part of a
    /// method's preparation that the scene did once for every method, which a timing of the
    /// method alone should still count.
    pub fn shared_seconds(&self, used: SharedUse) -> f64 {
        let world = self.shared.world.get().filter(|_| used.world);
        let bvh = self.shared.bvh.get().filter(|_| used.bvh);
        world.map_or(0.0, |w| w.1) + bvh.map_or(0.0, |b| b.1)
    }

    /// A scene holding one mesh at the origin.
    pub fn from_mesh(mesh: Mesh, stats: MeshStats) -> Self {
        Scene::new(
            vec![Instance {
                name: "mesh".into(),
                mesh: Arc::new(mesh),
                transform: Affine3A::IDENTITY,
                occluder: true,
                receiver: true,
                precomputed: Vec::new(),
            }],
            stats,
            None,
        )
    }

    /// A scene of several meshes, each at the origin, named `mesh0`, `mesh1`, ….
    pub fn from_meshes(meshes: Vec<Mesh>) -> Self {
        Scene::new(
            meshes
                .into_iter()
                .enumerate()
                .map(|(i, mesh)| Instance {
                    name: format!("mesh{i}"),
                    mesh: Arc::new(mesh),
                    transform: Affine3A::IDENTITY,
                    occluder: true,
                    receiver: true,
                    precomputed: Vec::new(),
                })
                .collect(),
            MeshStats::default(),
            None,
        )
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
            // A singular transform (a scale of 0 on an axis, a zero matrix) flattens the
            // object: its normals have no direction and its faces no area, so every method
            // would read it as open or skip it without a word. Measured by the volume its
            // axes span against their lengths, so that a small but regular scale passes.
            let m = inst.transform.matrix3;
            let lengths = m.x_axis.length() * m.y_axis.length() * m.z_axis.length();
            let volume = m.determinant().abs();
            if volume.is_nan() || volume <= 1e-6 * lengths {
                return Err(crate::Error::format(format!(
                    "object '{}' has a singular transform (a scale of 0 flattens it): its faces have no area or normal once placed",
                    inst.name
                )));
            }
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

    /// All instances transformed to world space and concatenated into one mesh, as a copy of
    /// its own (read-only users take [`Scene::world`]).
    pub fn world_mesh(&self) -> Mesh {
        match self.shared.world.get() {
            Some((world, _)) => Mesh::clone(world),
            None => Mesh::clone(&self.build_world()),
        }
    }

    /// Normals use the inverse transpose, so non-uniform scales keep them perpendicular.
    fn build_world(&self) -> Arc<Mesh> {
        if let [only] = &self.instances[..] {
            if only.transform == Affine3A::IDENTITY {
                return Arc::clone(&only.mesh);
            }
        }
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
        Arc::new(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::uv_sphere;
    use crate::method::{no_progress, Params, Receivers};

    /// Every method prepared for a scene reads one world mesh and one BVH; a clone shares
    /// them; changing the instances drops them.
    /// A scene of one untransformed mesh uses that mesh as its world mesh, not a copy; a moved
    /// one gets its own, transformed.
    #[test]
    fn one_untransformed_mesh_is_its_own_world() {
        let scene = Scene::from_mesh(uv_sphere(Vec3::ZERO, 1.0, 8, 16), MeshStats::default());
        assert!(Arc::ptr_eq(scene.world(), &scene.instances()[0].mesh));
        let mut moved = Scene::from_mesh(uv_sphere(Vec3::ZERO, 1.0, 8, 16), MeshStats::default());
        moved.instances_mut()[0].transform = Affine3A::from_translation(Vec3::X);
        assert!(!Arc::ptr_eq(moved.world(), &moved.instances()[0].mesh));
        assert_eq!(
            moved.world().positions[0],
            moved.instances()[0].mesh.positions[0] + Vec3::X
        );
    }

    #[test]
    fn world_mesh_and_bvh_are_built_once_and_shared() {
        let mut scene = Scene::from_mesh(uv_sphere(Vec3::ZERO, 1.0, 8, 16), MeshStats::default());
        assert_eq!(
            scene.shared_built(),
            SharedUse {
                world: false,
                bvh: false
            }
        );
        let reference =
            crate::registry::create("reference", &Params::new().with("samples", 8)).unwrap();
        let preview =
            crate::registry::create("reference", &Params::new().with("samples", 4)).unwrap();
        let discs = crate::registry::create("discs", &Params::new()).unwrap();
        let mut a = reference.prepare(&scene).unwrap();
        let b = preview.prepare(&scene).unwrap();
        let c = discs.prepare(&scene).unwrap();
        assert_eq!(
            scene.shared_built(),
            SharedUse {
                world: true,
                bvh: true
            }
        );
        assert_eq!(
            a.shared_use(),
            SharedUse {
                world: true,
                bvh: true
            }
        );
        assert_eq!(
            c.shared_use(),
            SharedUse {
                world: true,
                bvh: false
            }
        );
        // The scene's own handle and the two references': one BVH.
        assert_eq!(Arc::strong_count(scene.bvh()), 3);
        let clone = scene.clone();
        assert!(Arc::ptr_eq(clone.bvh(), scene.bvh()));
        assert!(Arc::ptr_eq(clone.world(), scene.world()));
        assert!(scene.shared_seconds(a.shared_use()) > 0.0);
        assert_eq!(
            scene.shared_seconds(SharedUse {
                world: false,
                bvh: false
            }),
            0.0
        );
        drop((b, c));
        let before = a.evaluate(&Receivers::Vertices, &no_progress).unwrap();
        // A second object: the cached world is dropped, so methods see both.
        scene.instances_mut().push(Instance {
            name: "second".into(),
            mesh: uv_sphere(Vec3::new(3.0, 0.0, 0.0), 1.0, 8, 16).into(),
            transform: Affine3A::IDENTITY,
            occluder: true,
            receiver: true,
            precomputed: Vec::new(),
        });
        assert_eq!(
            scene.shared_built(),
            SharedUse {
                world: false,
                bvh: false
            }
        );
        assert_eq!(
            scene.world().vertex_count(),
            2 * clone.world().vertex_count()
        );
        a.next_frame(&scene).unwrap();
        let after = a.evaluate(&Receivers::Vertices, &no_progress).unwrap();
        assert_eq!(after.visibility.len(), 2 * before.visibility.len());
    }
}
