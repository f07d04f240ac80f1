//! Wavefront OBJ reader.
//!
//! Hand-written on purpose: the `tobj` crate renumbers positions per object in first-use order
//! and drops positions that no face uses (the Stanford bunny's 1,113), which breaks aokit's
//! contract that per-vertex results come out one per input position, in input order. This reader
//! keeps positions as the file lists them, resolves negative (relative) indices, fans polygons
//! into triangles, and averages the `vn` normals referenced at each position's corners.

use crate::error::{Error, Result};
use crate::mesh::{Mesh, MeshStats};
use glam::{Vec2, Vec3};

pub(super) fn read_obj(bytes: &[u8]) -> Result<(Mesh, MeshStats)> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        Error::format(format!("line {line}: not UTF-8 text"))
    })?;
    let mut positions = Vec::new();
    let mut normals_in: Vec<Vec3> = Vec::new();
    let mut uvs_in: Vec<Vec2> = Vec::new();
    // Per face corner: (position, uv, normal), indices already resolved to 0-based.
    let mut corners: Vec<(usize, Option<usize>, Option<usize>)> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut corner_of_face_vertex: Vec<(usize, Option<usize>, Option<usize>)> = Vec::new();
    let mut stats = MeshStats::default();

    for (ln, raw) in text.lines().enumerate() {
        let line_no = ln + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut it = line.split_ascii_whitespace();
        let Some(tag) = it.next() else { continue };
        let err = |msg: String| Error::format(format!("line {line_no}: {msg}"));
        match tag {
            "v" => {
                let p = parse_vec3(&mut it).map_err(err)?;
                // Here, with the line and OBJ's own numbering from 1, rather than by the
                // mesh check's count from 0 (which read "vertex 0" for the file's first).
                if let Some(problem) = crate::mesh::coordinate_problem(p) {
                    return Err(err(format!("vertex {} {problem}", positions.len() + 1)));
                }
                positions.push(p)
            }
            "vn" => normals_in.push(parse_vec3(&mut it).map_err(err)?),
            "vt" => {
                let u = parse_f32(it.next()).map_err(err)?;
                let v = match it.next() {
                    Some(s) => parse_f32(Some(s)).map_err(err)?,
                    None => 0.0,
                };
                uvs_in.push(Vec2::new(u, v));
            }
            "f" => {
                corner_of_face_vertex.clear();
                for tok in it {
                    let c = parse_corner(tok, positions.len(), uvs_in.len(), normals_in.len())
                        .map_err(err)?;
                    corner_of_face_vertex.push(c);
                }
                if corner_of_face_vertex.len() < 3 {
                    return Err(err(format!(
                        "face has {} corners, needs at least 3 (file truncated?)",
                        corner_of_face_vertex.len()
                    )));
                }
                if corner_of_face_vertex.len() > 3 {
                    stats.polygons_triangulated += 1;
                }
                for k in 1..corner_of_face_vertex.len() - 1 {
                    let tri = [0, k, k + 1].map(|j| corner_of_face_vertex[j]);
                    faces.push(tri.map(|c| c.0 as u32));
                    corners.extend_from_slice(&tri);
                }
            }
            _ => {} // o, g, s, usemtl, mtllib, l, p: nothing aokit needs
        }
    }
    if let Some(&(p, _, _)) = corners.iter().find(|c| c.0 >= positions.len()) {
        return Err(Error::format(format!(
            "{}a face references vertex {} but the file defines {}",
            line_of_reference(text, 0, p),
            p + 1,
            positions.len()
        )));
    }
    if let Some(&(_, t, _)) = corners
        .iter()
        .find(|c| c.1.is_some_and(|t| t >= uvs_in.len()))
    {
        return Err(Error::format(format!(
            "{}a face references texture coordinate {} but the file defines {}",
            line_of_reference(text, 1, t.unwrap()),
            t.unwrap() + 1,
            uvs_in.len()
        )));
    }
    if let Some(&(_, _, n)) = corners
        .iter()
        .find(|c| c.2.is_some_and(|n| n >= normals_in.len()))
    {
        return Err(Error::format(format!(
            "{}a face references normal {} but the file defines {}",
            line_of_reference(text, 2, n.unwrap()),
            n.unwrap() + 1,
            normals_in.len()
        )));
    }

    let n = positions.len();
    let normals = if !corners.is_empty() && corners.iter().all(|c| c.2.is_some()) {
        if let Some(i) = normals_in.iter().position(|v| !v.is_finite()) {
            return Err(Error::format(format!("normal {} is not finite", i + 1)));
        }
        let mut sum = vec![Vec3::ZERO; n];
        for &(p, _, nrm) in &corners {
            sum[p] += normals_in[nrm.unwrap()].normalize_or_zero();
        }
        Some(sum)
    } else {
        None
    };
    // UVs per triangle corner (a position on a seam has several), flipped in v from OBJ's
    // bottom-left origin to glTF's top-left one.
    let corner_uvs = if !corners.is_empty() && corners.iter().all(|c| c.1.is_some()) {
        let uv = |c: &(usize, Option<usize>, Option<usize>)| {
            let t = uvs_in[c.1.unwrap()];
            Vec2::new(t.x, 1.0 - t.y)
        };
        Some(
            corners
                .chunks_exact(3)
                .map(|c| [uv(&c[0]), uv(&c[1]), uv(&c[2])])
                .collect(),
        )
    } else {
        None
    };
    let (mesh, mut mesh_stats) =
        Mesh::from_parts_with_corner_uvs(positions, faces, normals, corner_uvs)?;
    mesh_stats.polygons_triangulated = stats.polygons_triangulated;
    Ok((mesh, mesh_stats))
}

fn parse_f32(s: Option<&str>) -> std::result::Result<f32, String> {
    let s = s.ok_or_else(|| "missing coordinate (file truncated?)".to_string())?;
    s.parse::<f32>()
        .map_err(|_| format!("'{s}' is not a number"))
}

fn parse_vec3<'a>(it: &mut impl Iterator<Item = &'a str>) -> std::result::Result<Vec3, String> {
    Ok(Vec3::new(
        parse_f32(it.next())?,
        parse_f32(it.next())?,
        parse_f32(it.next())?,
    ))
}

/// Resolves one `v`, `v/t`, `v//n` or `v/t/n` corner; negative indices count back from the
/// elements defined so far. Positive indices are range-checked once the whole file is read.
/// `"line N: "` for the first face line whose corners name item `index` (from 0) in `slot`
/// (0 vertex, 1 texture coordinate, 2 normal) by a positive index, else `""`. Forward
/// references are only known to be out of range at the end of the file, so the line is found
/// again here, on the error path only, rather than kept for every face.
fn line_of_reference(text: &str, slot: usize, index: usize) -> String {
    let names = |tok: &str| {
        tok.split('/')
            .nth(slot)
            .and_then(|s| s.parse::<i64>().ok())
            .is_some_and(|i| i > 0 && i as usize - 1 == index)
    };
    text.lines()
        .position(|raw| {
            let mut it = raw.split('#').next().unwrap_or("").split_ascii_whitespace();
            it.next() == Some("f") && it.any(names)
        })
        .map_or_else(String::new, |ln| format!("line {}: ", ln + 1))
}

fn parse_corner(
    tok: &str,
    nv: usize,
    nt: usize,
    nn: usize,
) -> std::result::Result<(usize, Option<usize>, Option<usize>), String> {
    let mut parts = tok.split('/');
    let resolve = |s: &str, count: usize, what: &str| -> std::result::Result<usize, String> {
        let i: i64 = s
            .parse()
            .map_err(|_| format!("'{tok}' is not a face corner"))?;
        if i > 0 {
            Ok(i as usize - 1)
        } else if i < 0 && (-i) as usize <= count {
            Ok((count as i64 + i) as usize)
        } else {
            Err(format!("{what} index {i} is out of range"))
        }
    };
    let v = resolve(parts.next().unwrap_or(""), nv, "vertex")?;
    let t = match parts.next() {
        Some("") | None => None,
        Some(s) => Some(resolve(s, nt, "texture coordinate")?),
    };
    let n = match parts.next() {
        Some("") | None => None,
        Some(s) => Some(resolve(s, nn, "normal")?),
    };
    Ok((v, t, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_input_order_and_unused_vertices() {
        let src = b"v 9 9 9\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 2 3 4 5\n";
        let (m, s) = read_obj(src).unwrap();
        assert_eq!(m.positions.len(), 5);
        assert_eq!(m.positions[0], Vec3::splat(9.0));
        assert_eq!(m.triangles, vec![[1, 2, 3], [1, 3, 4]]);
        assert_eq!(s.unused_vertices, 1);
        assert_eq!(s.polygons_triangulated, 1);
        assert!((m.normals[1].z - 1.0).abs() < 1e-6);
    }

    #[test]
    fn negative_indices_and_file_normals() {
        let src = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 -2\nf -3//-1 -2//-1 -1//-1\n";
        let (m, s) = read_obj(src).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert!(s.normals_from_file);
        assert_eq!(m.normals[0], Vec3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn errors_name_the_line() {
        let e = read_obj(b"v 0 0 0\nv 1 x 0\n").unwrap_err();
        assert_eq!(e.message, "line 2: 'x' is not a number");
        let e = read_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n").unwrap_err();
        assert!(e.message.contains("vertex 7"), "{}", e.message);
        let e = read_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n").unwrap_err();
        assert!(
            e.message.starts_with("line 4: face has 2 corners"),
            "{}",
            e.message
        );
        let e = read_obj(b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_err();
        assert!(e.message.contains("non-finite"), "{}", e.message);
    }
}
