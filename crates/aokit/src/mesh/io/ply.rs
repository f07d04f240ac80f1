//! PLY reader (ascii and binary, through `ply-rs-bw`) and writer (binary, direct).
//!
//! Output: `binary_little_endian` with `float x y z`, `float nx ny nz`, `float visibility`
//! (1 = open, linear) and grey `uchar red green blue` (the same value sRGB-encoded, as 8-bit vertex
//! colours are read: Blender's importer decodes them as sRGB, and MeshLab shows them as they are on
//! an sRGB display), then `list uchar int vertex_indices`. The float property is the data; the
//! colours are for display.

use super::Quantity;
use crate::error::{Error, Result};
use crate::mesh::{Mesh, MeshStats};
use glam::{Vec2, Vec3};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::DefaultElement;

pub(super) fn read_ply(bytes: &[u8]) -> Result<(Mesh, MeshStats)> {
    let mut src = bytes;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut src)
        .map_err(|e| Error::format(format!("malformed PLY: {e}")))?;
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| Error::format("no 'vertex' element"))?;
    let get = |el: &DefaultElement, key: &str, i: usize| -> Result<f32> {
        el.get(key)
            .and_then(|p| p.to_f32_lossy())
            .ok_or_else(|| Error::format(format!("vertex {i} has no scalar property '{key}'")))
    };
    let mut positions = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        positions.push(Vec3::new(get(v, "x", i)?, get(v, "y", i)?, get(v, "z", i)?));
    }
    let has = |key: &str| vertices.first().is_some_and(|v| v.contains_key(key));
    let normals = if has("nx") && has("ny") && has("nz") {
        let mut n = Vec::with_capacity(vertices.len());
        for (i, v) in vertices.iter().enumerate() {
            n.push(Vec3::new(
                get(v, "nx", i)?,
                get(v, "ny", i)?,
                get(v, "nz", i)?,
            ));
        }
        Some(n)
    } else {
        None
    };
    let uv_keys = [("s", "t"), ("u", "v"), ("texture_u", "texture_v")];
    let uvs = match uv_keys.iter().find(|(u, v)| has(u) && has(v)) {
        Some((u, v)) => {
            let mut out = Vec::with_capacity(vertices.len());
            for (i, el) in vertices.iter().enumerate() {
                // Flipped in v: PLY tools use OpenGL's bottom-left origin, aokit glTF's.
                out.push(Vec2::new(get(el, u, i)?, 1.0 - get(el, v, i)?));
            }
            Some(out)
        }
        None => None,
    };

    let faces = ply.payload.get("face").map(Vec::as_slice).unwrap_or(&[]);
    let strips = ply
        .payload
        .get("tristrips")
        .map(Vec::as_slice)
        .unwrap_or(&[]);
    if faces.is_empty() && strips.is_empty() {
        // Name what the file does hold, so an unsupported face element is not just "no faces".
        let others: Vec<_> = ply
            .payload
            .iter()
            .filter(|(name, els)| name.as_str() != "vertex" && !els.is_empty())
            .map(|(name, els)| format!("{name} ({})", els.len()))
            .collect();
        return Err(Error::format(if others.is_empty() {
            "no faces: neither a 'face' nor a 'tristrips' element has entries".to_string()
        } else {
            format!(
                "no faces: neither a 'face' nor a 'tristrips' element has entries (the file holds: {})",
                others.join(", ")
            )
        }));
    }
    let mut stats = MeshStats::default();
    let mut triangles = Vec::with_capacity(faces.len());
    for (f, face) in faces.iter().enumerate() {
        let idx = index_list(face, "face", f)?
            .into_iter()
            .map(|i| {
                u32::try_from(i)
                    .map_err(|_| Error::format(format!("face {f} has a negative index {i}")))
            })
            .collect::<Result<Vec<u32>>>()?;
        if idx.len() < 3 {
            return Err(Error::format(format!(
                "face {f} has {} corners, needs at least 3",
                idx.len()
            )));
        }
        if idx.len() > 3 {
            stats.polygons_triangulated += 1;
        }
        for k in 1..idx.len() - 1 {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    for (s, strip) in strips.iter().enumerate() {
        strip_triangles(&index_list(strip, "tristrips", s)?, s, &mut triangles)?;
    }
    let (mesh, mut s) = Mesh::from_parts(positions, triangles, normals, uvs)?;
    s.polygons_triangulated = stats.polygons_triangulated;
    Ok((mesh, s))
}

/// The `vertex_indices` (or `vertex_index`) list of entry `i` of element `element`, signed.
fn index_list(entry: &DefaultElement, element: &str, i: usize) -> Result<Vec<i64>> {
    use ply_rs_bw::ply::Property as P;
    let list = entry
        .get("vertex_indices")
        .or_else(|| entry.get("vertex_index"))
        .ok_or_else(|| Error::format(format!("{element} {i} has no 'vertex_indices' list")))?;
    Ok(match list {
        P::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => {
            return Err(Error::format(format!(
                "{element} {i}: 'vertex_indices' is not a list of integers"
            )))
        }
    })
}

/// Appends the triangles of one triangle strip (the `tristrips` element of Turk's PLY and the
/// Stanford scans): `-1` restarts the strip, and every second triangle is flipped so that all
/// keep the strip's winding. Triangles with a repeated corner are the strips' joints (the
/// swaps that turn a strip), not geometry, and are dropped.
fn strip_triangles(idx: &[i64], strip: usize, out: &mut Vec<[u32; 3]>) -> Result<()> {
    for run in idx.split(|&i| i == -1) {
        let run = run
            .iter()
            .map(|&i| {
                u32::try_from(i).map_err(|_| {
                    Error::format(format!(
                        "tristrips {strip} has an index {i} (only -1, a restart, may be negative)"
                    ))
                })
            })
            .collect::<Result<Vec<u32>>>()?;
        for (k, w) in run.windows(3).enumerate() {
            let (a, b, c) = (w[0], w[1], w[2]);
            if a == b || b == c || a == c {
                continue;
            }
            out.push(if k % 2 == 0 { [a, b, c] } else { [b, a, c] });
        }
    }
    Ok(())
}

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
    let mut body = Vec::with_capacity(mesh.vertex_count() * 31 + mesh.triangles.len() * 13);
    for ((&p, &n), &v) in mesh.positions.iter().zip(&mesh.normals).zip(values) {
        for x in [p.x, p.y, p.z, n.x, n.y, n.z, v] {
            body.extend_from_slice(&x.to_le_bytes());
        }
        body.extend_from_slice(&[linear_to_srgb_u8(v); 3]);
    }
    for t in &mesh.triangles {
        body.push(3);
        for &i in t {
            body.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    super::write_atomic(path, |w| {
        w.write_all(header.as_bytes())?;
        w.write_all(&body)
    })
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
    let mut body = Vec::with_capacity(mesh.vertex_count() * 39 + mesh.triangles.len() * 13);
    for ((&p, &n), &c) in mesh.positions.iter().zip(&mesh.normals).zip(rgb) {
        for x in [p.x, p.y, p.z, n.x, n.y, n.z, c.x, c.y, c.z] {
            body.extend_from_slice(&x.to_le_bytes());
        }
        body.extend_from_slice(&[
            linear_to_srgb_u8(c.x),
            linear_to_srgb_u8(c.y),
            linear_to_srgb_u8(c.z),
        ]);
    }
    for t in &mesh.triangles {
        body.push(3);
        for &i in t {
            body.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    super::write_atomic(path, |w| {
        w.write_all(header.as_bytes())?;
        w.write_all(&body)
    })
}
