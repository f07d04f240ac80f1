//! The fixed suites `aokit report` runs: what is measured, at which sizes and sample counts.
//!
//! Decisions, as a user comparing AO methods would want them:
//! - every method runs at its *representative* preset (the one named `default`, else the middle
//!   one of those `aokit compare` runs by default); the `default` suite adds every compared
//!   preset, so the error-against-time plots show each method's range;
//! - the reference is the `reference` method with `reference_samples` rays per receiver and seed
//!   `seed + 1`, independent of the reference rows (seed `seed`) judged against it;
//! - pixel views search, and judge, within a tenth of the scene's diagonal (the screen-space
//!   methods' default radius), as `aokit compare --view` does.

/// A skinned character judged on held-out poses.
#[derive(Debug, Clone, Copy)]
pub struct CharacterCase {
    pub id: &'static str,
    /// Under the report's assets folder.
    pub asset: &'static str,
    /// A clip left out of training (judged as a second held-out group), when it has several.
    pub test_clip: Option<&'static str>,
}

/// One suite's settings (all written into results.json).
#[derive(Debug, Clone)]
pub struct Suite {
    pub name: &'static str,
    pub about: &'static str,
    /// Rays per receiver of the reference everything is judged against.
    pub reference_samples: u32,
    pub pixel_reference_samples: u32,
    /// Self-occlusion meshes: (id, asset).
    pub meshes: &'static [(&'static str, &'static str)],
    /// Every preset `aokit compare` runs, or only each method's representative one.
    pub every_preset: bool,
    /// Frames of the rigid-object scene's animation.
    pub scene_frames: u32,
    /// The image-space view, and the pictures of per-vertex results.
    pub view: (u32, u32),
    pub picture: (u32, u32),
    pub characters: &'static [CharacterCase],
    /// Training poses per clip, and their reference rays.
    pub training_frames: u32,
    pub training_samples: u32,
    /// Held-out poses judged per group (spread over the group).
    pub held_out_poses: usize,
    /// Held-out poses of the character view (image-space methods on a deforming mesh).
    pub view_poses: usize,
    /// Complexity sweeps.
    pub vertex_sweep: &'static [usize],
    /// Vertices of the mesh the direction sweep runs on.
    pub direction_sweep_vertices: usize,
    pub occluder_sweep: &'static [usize],
    /// Ground-grid subdivisions of the receiver sweep ((n + 1)² receivers).
    pub receiver_sweep: &'static [u32],
    pub pixel_sweep: &'static [(u32, u32)],
    /// Each sweep point is the fastest of this many runs.
    pub sweep_repeats: usize,
}

const MESHES: &[(&str, &str)] = &[
    ("bunny", "stanford-bunny.obj"),
    ("spot", "spot.obj"),
    ("teapot", "teapot.obj"),
];

const CESIUM_MAN: CharacterCase = CharacterCase {
    id: "cesiumman",
    asset: "animated/CesiumMan.glb",
    test_clip: None,
};

const FOX: CharacterCase = CharacterCase {
    id: "fox",
    asset: "animated/Fox.glb",
    test_clip: Some("Run"),
};

pub const SUITES: &[Suite] = &[
    Suite {
        name: "quick",
        about: "every method and scene at reduced sizes and sample counts (a few minutes on 2 cores; what CI runs)",
        reference_samples: 1024,
        pixel_reference_samples: 512,
        meshes: MESHES,
        every_preset: false,
        scene_frames: 2,
        view: (320, 180),
        picture: (256, 192),
        characters: &[CESIUM_MAN],
        training_frames: 16,
        training_samples: 128,
        held_out_poses: 6,
        view_poses: 2,
        vertex_sweep: &[2000, 4000, 8000, 16000],
        direction_sweep_vertices: 4000,
        occluder_sweep: &[1, 2, 4, 8],
        receiver_sweep: &[16, 32, 64],
        pixel_sweep: &[(160, 90), (320, 180), (640, 360)],
        sweep_repeats: 2,
    },
    Suite {
        name: "default",
        about: "every compared preset, both characters (Fox's Run clip held out), larger views and sweeps",
        reference_samples: 4096,
        pixel_reference_samples: 1024,
        meshes: MESHES,
        every_preset: true,
        scene_frames: 5,
        view: (640, 360),
        picture: (320, 240),
        characters: &[CESIUM_MAN, FOX],
        training_frames: 60,
        training_samples: 256,
        held_out_poses: 12,
        view_poses: 4,
        vertex_sweep: &[2000, 4000, 8000, 16000, 32000],
        direction_sweep_vertices: 8000,
        occluder_sweep: &[1, 2, 4, 8, 16],
        receiver_sweep: &[16, 32, 64, 128],
        pixel_sweep: &[(160, 90), (320, 180), (640, 360), (1280, 720)],
        sweep_repeats: 3,
    },
    Suite {
        name: "smoke",
        about: "every stage at tiny sizes (seconds), to test the pipeline; its numbers mean little",
        reference_samples: 64,
        pixel_reference_samples: 16,
        meshes: &[("spot", "spot.obj"), ("teapot", "teapot.obj")],
        every_preset: false,
        scene_frames: 1,
        view: (64, 36),
        picture: (64, 48),
        characters: &[CESIUM_MAN],
        training_frames: 4,
        training_samples: 16,
        held_out_poses: 2,
        view_poses: 1,
        vertex_sweep: &[500, 1000],
        direction_sweep_vertices: 500,
        occluder_sweep: &[1, 2],
        receiver_sweep: &[8, 16],
        pixel_sweep: &[(32, 18), (64, 36)],
        sweep_repeats: 1,
    },
];

/// The suite `name`, or an error listing them.
pub fn suite(name: &str) -> anyhow::Result<&'static Suite> {
    SUITES.iter().find(|s| s.name == name).ok_or_else(|| {
        let names: Vec<&str> = SUITES.iter().map(|s| s.name).collect();
        anyhow::anyhow!("unknown suite '{name}' (known: {})", names.join(", "))
    })
}

impl Suite {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "name": self.name,
            "about": self.about,
            "reference_samples": self.reference_samples,
            "pixel_reference_samples": self.pixel_reference_samples,
            "meshes": self.meshes.iter().map(|m| m.1).collect::<Vec<_>>(),
            "every_preset": self.every_preset,
            "scene_frames": self.scene_frames,
            "view": [self.view.0, self.view.1],
            "picture": [self.picture.0, self.picture.1],
            "characters": self.characters.iter().map(|c| serde_json::json!({
                "asset": c.asset, "test_clip": c.test_clip,
            })).collect::<Vec<_>>(),
            "training_frames": self.training_frames,
            "training_samples": self.training_samples,
            "held_out_poses": self.held_out_poses,
            "view_poses": self.view_poses,
            "vertex_sweep": self.vertex_sweep,
            "direction_sweep_vertices": self.direction_sweep_vertices,
            "occluder_sweep": self.occluder_sweep,
            "receiver_sweep": self.receiver_sweep,
            "pixel_sweep": self.pixel_sweep.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
            "sweep_repeats": self.sweep_repeats,
        })
    }
}
