//! `aokit info FILE`: what a mesh, scene or character file holds, before anything is baked.
//!
//! Every supported format goes through the same loader as `bake` (so what `info` reports is what
//! a bake would see): vertices, triangles, vertices no face uses, degenerate triangles skipped,
//! world-space bounds, the parts (glTF primitives, scene-file objects), the UV tiles the default
//! set occupies (with UDIM numbers), and for glTF the materials, UV sets, skins and animation
//! clips with their durations. The up axis: glTF and scene files are Y-up by definition; OBJ and
//! PLY carry none, so `info` guesses from a flat base (the largest area facing down within 2 %
//! of the bottom along an axis), else says it cannot tell.

use aokit::mesh::io::{self, Format};
use aokit::mesh::Mesh;
use glam::Vec3;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// A mesh (.obj, .ply, .gltf, .glb) or scene file (.json).
    pub input: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The axis a flat base faces away from, e.g. `+y`: the largest area facing straight down
/// (within 10°) within 2 % of the bottom along an axis, when it is at least 1 % of the surface
/// and three times the runner-up's; else None (spot, a cow on rounded hooves, gives none).
pub(crate) fn guess_up(mesh: &Mesh) -> Option<String> {
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    let total: f32 = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let mut bases: Vec<(f32, String)> = Vec::new();
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            let down = -sign * Vec3::AXES[axis];
            let bottom = if sign > 0.0 { lo[axis] } else { hi[axis] };
            let band = 0.02 * extent[axis].max(1e-30);
            let mut area = 0.0;
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                let n = (b - a).cross(c - a);
                let len = n.length();
                let centroid = (a + b + c) / 3.0;
                if len > 0.0 && n.dot(down) / len > 0.985 && (centroid[axis] - bottom).abs() <= band
                {
                    area += 0.5 * len;
                }
            }
            let name = format!(
                "{}{}",
                if sign > 0.0 { "+" } else { "-" },
                ["x", "y", "z"][axis]
            );
            bases.push((area, name));
        }
    }
    bases.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (best, second) = (&bases[0], &bases[1]);
    (best.0 >= 0.01 * total && best.0 >= 3.0 * second.0).then(|| best.1.clone())
}

pub fn run(a: InfoArgs) -> anyhow::Result<()> {
    let format = Format::from_path(&a.input)?;
    let root = crate::common::reference_root();
    let scene = io::load_with(
        &a.input,
        &io::LoadOptions {
            root: root.clone(),
            ..Default::default()
        },
    )?;
    let mesh = scene.world_mesh();
    let (lo, hi) = mesh.bounds();
    let stats = &scene.stats;
    let up = match format {
        Format::Gltf | Format::Glb => "+y (glTF is Y-up)".to_string(),
        Format::Scene => {
            let u = scene.up.unwrap_or(glam::Vec3::Y);
            let axis = ["x", "y", "z"][u.abs().max_position()];
            let sign = if u.max_element() > 0.0 { "+" } else { "-" };
            format!("{sign}{axis} (the scene file's \"up\", +y when it says none)")
        }
        Format::Obj | Format::Ply => match guess_up(&mesh) {
            Some(axis) => format!("{axis} (guessed from a flat base; the format carries none)"),
            None => "unknown (no flat base; the format carries none)".to_string(),
        },
    };
    let tiles = mesh
        .corner_uvs
        .is_some()
        .then(|| aokit::texture::UvTiles::of(&mesh, 1024))
        .transpose()?;
    let gltf = match format {
        Format::Gltf | Format::Glb => {
            let bytes = aokit::mesh::io::read_regular(&a.input)?;
            Some(
                io::gltf_summary(&bytes, a.input.parent(), &root)
                    .map_err(|e| e.with_path(&a.input))?,
            )
        }
        _ => None,
    };
    let parts: Vec<String> = scene.instances().iter().map(|i| i.name.clone()).collect();
    let tile_list: Vec<serde_json::Value> = tiles
        .as_ref()
        .map(|t| {
            t.home
                .iter()
                .map(|(tile, n)| json!({"u": tile.u, "v": tile.v, "udim": tile.udim(), "triangles": n}))
                .collect()
        })
        .unwrap_or_default();
    if a.json {
        let mut j = json!({
            "input": a.input.display().to_string(),
            "format": format!("{format:?}").to_lowercase(),
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangles.len(),
            "unused_vertices": stats.unused_vertices,
            "degenerate_triangles": stats.degenerate_triangles,
            "polygons_triangulated": stats.polygons_triangulated,
            "normals_from_file": stats.normals_from_file,
            "bounds": {"min": lo.to_array(), "max": hi.to_array()},
            "diagonal": (hi - lo).length(),
            "up": up,
            "parts": parts,
            "occluders": scene.instances().iter().filter(|i| i.occluder).count(),
            "uvs": mesh.corner_uvs.is_some(),
            "uv_tiles": tile_list,
        });
        if let Some(g) = &gltf {
            j["gltf"] = json!({
                "nodes": g.nodes, "meshes": g.meshes, "primitives": g.primitives,
                "materials": g.materials, "textures": g.textures, "uv_sets": g.uv_sets,
                "skins": g.skins, "generator": g.generator,
                "clips": g.animations.iter().map(|(n, d)| json!({"name": n, "duration": d})).collect::<Vec<_>>(),
            });
        }
        println!("{j}");
        return Ok(());
    }
    println!("{} ({format:?})", a.input.display());
    println!(
        "  {} vertices ({} used by no face), {} triangles ({} degenerate skipped, {} polygons split)",
        mesh.vertex_count(),
        stats.unused_vertices,
        mesh.triangles.len(),
        stats.degenerate_triangles,
        stats.polygons_triangulated
    );
    println!(
        "  bounds [{:.4}, {:.4}, {:.4}] to [{:.4}, {:.4}, {:.4}], diagonal {:.4}",
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z,
        (hi - lo).length()
    );
    println!("  up: {up}");
    let shown: Vec<&str> = parts.iter().take(8).map(String::as_str).collect();
    println!(
        "  {} part(s){}: {}{}",
        parts.len(),
        if scene.instances().iter().any(|i| !i.occluder) {
            " (some receivers only)"
        } else {
            ""
        },
        shown.join(", "),
        if parts.len() > 8 { ", …" } else { "" }
    );
    match &tiles {
        None => println!("  UVs: none"),
        Some(t) => {
            let names: Vec<String> = t
                .home
                .iter()
                .map(|(tile, n)| match tile.udim() {
                    Some(u) => format!("{u} (u {}, v {}: {n} triangles)", tile.u, tile.v),
                    None => format!("u {}, v {} (no UDIM number: {n} triangles)", tile.u, tile.v),
                })
                .collect();
            println!("  UV tiles: {}", names.join("; "));
        }
    }
    if let Some(g) = &gltf {
        println!(
            "  glTF: {} nodes, {} meshes, {} primitives, {} materials, {} textures, {} UV set(s), {} skin(s){}",
            g.nodes,
            g.meshes,
            g.primitives,
            g.materials,
            g.textures,
            g.uv_sets,
            g.skins,
            g.generator
                .as_ref()
                .map(|s| format!(", made by {s}"))
                .unwrap_or_default()
        );
        if g.animations.is_empty() {
            println!("  clips: none");
        } else {
            let clips: Vec<String> = g
                .animations
                .iter()
                .map(|(n, d)| format!("{n} ({d:.3} s)"))
                .collect();
            println!("  clips: {}", clips.join(", "));
        }
    }
    Ok(())
}
