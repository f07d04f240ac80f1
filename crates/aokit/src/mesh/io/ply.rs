//! PLY writer (binary, direct); the reader is [`super::ply_read`].
//!
//! Output: `binary_little_endian` with `float x y z`, `float nx ny nz`, `float visibility`
//! (1 = open, linear) and grey `uchar red green blue` (the same value sRGB-encoded, as 8-bit vertex
//! colours are read: Blender's importer decodes them as sRGB, and MeshLab shows them as they are on
//! an sRGB display), then `list uchar int vertex_indices`. The float property is the data; the
//! colours are for display.

use super::Quantity;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use glam::Vec3;

/// Writes `mesh` with one visibility value per vertex (see the module header for the layout).
///
/// Written directly rather than through `ply-rs-bw`'s writer: its payload is one `IndexMap` of
/// boxed properties per element, which made writing the bunny cost about 0.1 s of allocation;
/// the fixed binary layout here is a few lines and is read back by the crate's parser in tests.
pub fn write_ply(path: &std::path::Path, mesh: &Mesh, visibility: &[f32]) -> Result<()> {
    write_ply_as(path, mesh, visibility, Quantity::Visibility)
}

/// Like [`write_ply`], for values of either [`Quantity`]; the property is named after it.
pub fn write_ply_as(
    path: &std::path::Path,
    mesh: &Mesh,
    values: &[f32],
    quantity: Quantity,
) -> Result<()> {
    super::check_values(values, mesh.vertex_count())?;
    check_finite_geometry(mesh)?;
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment aokit {} ambient occlusion: {}; colours sRGB\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float {}\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        quantity.meaning(),
        mesh.vertex_count(),
        quantity.name(),
        mesh.triangles.len()
    );
    // Streamed record by record into the file's buffered writer: a body built in memory first
    // held 285 MB for a 10M-triangle mesh, the largest allocation of its bake after the BVH.
    super::write_atomic(path, |w| {
        w.write_all(header.as_bytes())?;
        for ((&p, &n), &v) in mesh.positions.iter().zip(&mesh.normals).zip(values) {
            let mut record = [0u8; 31];
            for (k, x) in [p.x, p.y, p.z, n.x, n.y, n.z, v].into_iter().enumerate() {
                record[4 * k..4 * k + 4].copy_from_slice(&x.to_le_bytes());
            }
            record[28..].fill(linear_to_srgb_u8(v));
            w.write_all(&record)?;
        }
        write_faces(w, &mesh.triangles)
    })
}

/// The face element: `3` and three `int` indices per triangle.
fn write_faces(w: &mut dyn std::io::Write, triangles: &[[u32; 3]]) -> std::io::Result<()> {
    for t in triangles {
        let mut record = [3u8; 13];
        for (k, &i) in t.iter().enumerate() {
            record[1 + 4 * k..5 + 4 * k].copy_from_slice(&(i as i32).to_le_bytes());
        }
        w.write_all(&record)?;
    }
    Ok(())
}

/// Refuses to write a mesh with a non-finite position or normal (a PLY reader would read `inf`
/// back; a glTF writer would put `null` into the accessor's bounds): one line naming the vertex.
pub(super) fn check_finite_geometry(mesh: &Mesh) -> Result<()> {
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        let p = mesh.positions[i];
        return Err(Error::parameter(format!(
            "refusing to write vertex {i}: its position ({}, {}, {}) is not finite",
            p.x, p.y, p.z
        )));
    }
    if let Some(i) = mesh.normals.iter().position(|n| !n.is_finite()) {
        let n = mesh.normals[i];
        return Err(Error::parameter(format!(
            "refusing to write vertex {i}: its normal ({}, {}, {}) is not finite",
            n.x, n.y, n.z
        )));
    }
    Ok(())
}

/// Maps [0, 1] to 0–255 with rounding.
pub(crate) fn unit_to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// Maps linear [0, 1] to 8-bit sRGB (IEC 61966-2-1), as tools read 8-bit vertex colours:
/// Blender's PLY importer decodes them as sRGB, so a linear 0.5 written as 128 displayed as
/// 0.21; written as 188 it arrives as 0.5.
pub(crate) fn linear_to_srgb_u8(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    unit_to_u8(s)
}

/// Writes `mesh` with one linear RGB value per vertex: `float r g b` (unclamped, linear) and
/// `uchar red green blue` (clamped to [0, 1], sRGB-encoded).
pub fn write_ply_rgb(path: &std::path::Path, mesh: &Mesh, rgb: &[Vec3]) -> Result<()> {
    if rgb.len() != mesh.vertex_count() || rgb.iter().any(|c| !c.is_finite()) {
        return Err(Error::parameter(
            "one finite RGB value per vertex is needed",
        ));
    }
    check_finite_geometry(mesh)?;
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment aokit {} per-vertex radiance, linear RGB floats, sRGB colours\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float r\nproperty float g\nproperty float b\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        mesh.vertex_count(),
        mesh.triangles.len()
    );
    super::write_atomic(path, |w| {
        w.write_all(header.as_bytes())?;
        for ((&p, &n), &c) in mesh.positions.iter().zip(&mesh.normals).zip(rgb) {
            let mut record = [0u8; 39];
            for (k, x) in [p.x, p.y, p.z, n.x, n.y, n.z, c.x, c.y, c.z]
                .into_iter()
                .enumerate()
            {
                record[4 * k..4 * k + 4].copy_from_slice(&x.to_le_bytes());
            }
            record[36] = linear_to_srgb_u8(c.x);
            record[37] = linear_to_srgb_u8(c.y);
            record[38] = linear_to_srgb_u8(c.z);
            w.write_all(&record)?;
        }
        write_faces(w, &mesh.triangles)
    })
}
