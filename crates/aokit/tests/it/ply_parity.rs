//! aokit's PLY reader against the `ply-rs-bw` crate it replaced: on generated files of every
//! encoding, property type and layout, both give the same mesh; on every truncation of them,
//! aokit's reader fails cleanly wherever the data it needs is cut.

use aokit::mesh::io::{load_bytes, Format};
use aokit::mesh::{Mesh, MeshStats};
use glam::{Vec2, Vec3};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

/// The mesh as `ply-rs-bw` reads it, mapped as aokit's reader documents (the code aokit used
/// before it read PLY itself).
fn oracle(bytes: &[u8]) -> Option<(Mesh, MeshStats)> {
    let mut src = bytes;
    let ply = Parser::<DefaultElement>::new().read_ply(&mut src).ok()?;
    let vertices = ply.payload.get("vertex")?;
    let get = |el: &DefaultElement, key: &str| el.get(key).and_then(|p| p.to_f32_lossy());
    let mut positions = Vec::new();
    for v in vertices {
        positions.push(Vec3::new(get(v, "x")?, get(v, "y")?, get(v, "z")?));
    }
    let has = |key: &str| vertices.first().is_some_and(|v| v.contains_key(key));
    let normals = if has("nx") && has("ny") && has("nz") {
        let mut n = Vec::new();
        for v in vertices {
            n.push(Vec3::new(get(v, "nx")?, get(v, "ny")?, get(v, "nz")?));
        }
        Some(n)
    } else {
        None
    };
    let uv_keys = [("s", "t"), ("u", "v"), ("texture_u", "texture_v")];
    let uvs = match uv_keys.iter().find(|(u, v)| has(u) && has(v)) {
        Some((u, v)) => {
            let mut out = Vec::new();
            for el in vertices {
                out.push(Vec2::new(get(el, u)?, 1.0 - get(el, v)?));
            }
            Some(out)
        }
        None => None,
    };
    let list = |e: &DefaultElement| -> Option<Vec<i64>> {
        Some(
            match e.get("vertex_indices").or_else(|| e.get("vertex_index"))? {
                Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
                Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
                Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
                Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
                Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
                Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
                _ => return None,
            },
        )
    };
    let mut triangles = Vec::new();
    let mut polygons = 0;
    for face in ply.payload.get("face").map(Vec::as_slice).unwrap_or(&[]) {
        let idx: Vec<u32> = list(face)?
            .into_iter()
            .map(|i| u32::try_from(i).ok())
            .collect::<Option<_>>()?;
        if idx.len() < 3 {
            return None;
        }
        polygons += (idx.len() > 3) as usize;
        for k in 1..idx.len() - 1 {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    for strip in ply
        .payload
        .get("tristrips")
        .map(Vec::as_slice)
        .unwrap_or(&[])
    {
        for run in list(strip)?.split(|&i| i == -1) {
            let run: Vec<u32> = run
                .iter()
                .map(|&i| u32::try_from(i).ok())
                .collect::<Option<_>>()?;
            for (k, w) in run.windows(3).enumerate() {
                let (a, b, c) = (w[0], w[1], w[2]);
                if a != b && b != c && a != c {
                    triangles.push(if k % 2 == 0 { [a, b, c] } else { [b, a, c] });
                }
            }
        }
    }
    let (mesh, mut stats) = Mesh::from_parts(positions, triangles, normals, uvs).ok()?;
    stats.polygons_triangulated = polygons;
    Some((mesh, stats))
}

/// A small deterministic generator (xorshift).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

#[derive(Clone, Copy)]
enum Enc {
    Ascii,
    Little,
    Big,
}

/// Values of one property type: its header name and how a value is written.
#[derive(Clone, Copy)]
struct Ty {
    name: &'static str,
    size: usize,
    float: bool,
}

const COORDS: [Ty; 4] = [
    Ty {
        name: "float",
        size: 4,
        float: true,
    },
    Ty {
        name: "float32",
        size: 4,
        float: true,
    },
    Ty {
        name: "double",
        size: 8,
        float: true,
    },
    Ty {
        name: "short",
        size: 2,
        float: false,
    },
];
const COUNTS: [Ty; 3] = [
    Ty {
        name: "uchar",
        size: 1,
        float: false,
    },
    Ty {
        name: "uint8",
        size: 1,
        float: false,
    },
    Ty {
        name: "int",
        size: 4,
        float: false,
    },
];
const INDICES: [Ty; 4] = [
    Ty {
        name: "int",
        size: 4,
        float: false,
    },
    Ty {
        name: "uint",
        size: 4,
        float: false,
    },
    Ty {
        name: "int32",
        size: 4,
        float: false,
    },
    Ty {
        name: "ushort",
        size: 2,
        float: false,
    },
];

fn put(out: &mut Vec<u8>, enc: Enc, ty: Ty, v: f64) {
    let bytes: Vec<u8> = match (ty.float, ty.size) {
        (true, 4) => (v as f32).to_le_bytes().to_vec(),
        (true, _) => v.to_le_bytes().to_vec(),
        (false, 1) => vec![v as i64 as u8],
        (false, 2) => (v as i64 as u16).to_le_bytes().to_vec(),
        (false, _) => (v as i64 as u32).to_le_bytes().to_vec(),
    };
    match enc {
        Enc::Ascii => {
            if ty.float {
                out.extend_from_slice(format!("{} ", v as f32).as_bytes());
            } else {
                out.extend_from_slice(format!("{} ", v as i64).as_bytes());
            }
        }
        Enc::Little => out.extend_from_slice(&bytes),
        Enc::Big => out.extend(bytes.iter().rev()),
    }
}

fn end_row(out: &mut Vec<u8>, enc: Enc) {
    if let Enc::Ascii = enc {
        out.pop();
        out.push(b'\n');
    }
}

/// One generated file: a bumpy grid of vertices with a random choice of every layout option,
/// and the byte offset where the data aokit needs ends (after the last face or strip).
fn generate(seed: u64) -> (Vec<u8>, usize) {
    let mut r = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) + 1);
    let enc = [Enc::Ascii, Enc::Little, Enc::Big][r.below(3) as usize];
    let coord = COORDS[r.below(4) as usize];
    let count_ty = COUNTS[r.below(3) as usize];
    let index_ty = INDICES[r.below(4) as usize];
    let normals = r.below(2) == 0;
    let uv = [
        None,
        Some(("s", "t")),
        Some(("u", "v")),
        Some(("texture_u", "texture_v")),
    ][r.below(4) as usize];
    let extra_scalar = r.below(2) == 0; // a `confidence` double before x
    let extra_list = r.below(3) == 0; // a list inside the vertex element
    let element_before = r.below(3) == 0; // a `camera` element before the vertices
    let strips = r.below(4) == 0;
    let quads = r.below(2) == 0;
    let face_extra = r.below(2) == 0; // a `flags` uchar after the index list
    let element_after = r.below(2) == 0;
    let side = 2 + r.below(5) as usize;
    let n = side * side;
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment generated {seed}\n",
        match enc {
            Enc::Ascii => "ascii",
            Enc::Little => "binary_little_endian",
            Enc::Big => "binary_big_endian",
        }
    );
    if element_before {
        header += "element camera 2\nproperty float view_px\nproperty list uchar float k\n";
    }
    header += &format!("obj_info grid {side}\nelement vertex {n}\n");
    if extra_scalar {
        header += "property double confidence\n";
    }
    for c in ["x", "y", "z"] {
        header += &format!("property {} {c}\n", coord.name);
    }
    if extra_list {
        header += "property list uchar ushort tags\n";
    }
    if normals {
        for c in ["nx", "ny", "nz"] {
            header += &format!("property float {c}\n");
        }
    }
    if let Some((u, v)) = uv {
        header += &format!("property float {u}\nproperty float {v}\n");
    }
    let cells = (side - 1) * (side - 1);
    let (element, list_name) = if strips {
        ("tristrips", "vertex_indices")
    } else {
        (
            "face",
            ["vertex_indices", "vertex_index"][r.below(2) as usize],
        )
    };
    let rows = if strips {
        1
    } else if quads {
        cells
    } else {
        2 * cells
    };
    header += &format!(
        "element {element} {rows}\nproperty list {} {} {list_name}\n",
        count_ty.name, index_ty.name
    );
    if face_extra {
        header += "property uchar flags\n";
    }
    if element_after {
        header += "element material 1\nproperty uchar red\n";
    }
    header += "end_header\n";
    let mut out = header.into_bytes();
    let f32t = Ty {
        name: "float",
        size: 4,
        float: true,
    };
    let u8t = Ty {
        name: "uchar",
        size: 1,
        float: false,
    };
    if element_before {
        for _ in 0..2 {
            put(&mut out, enc, f32t, 0.25);
            put(&mut out, enc, u8t, 2.0);
            put(&mut out, enc, f32t, 1.5);
            put(&mut out, enc, f32t, -2.0);
            end_row(&mut out, enc);
        }
    }
    for i in 0..n {
        let (a, b) = ((i % side) as f64, (i / side) as f64);
        if extra_scalar {
            put(
                &mut out,
                enc,
                Ty {
                    name: "double",
                    size: 8,
                    float: true,
                },
                0.5,
            );
        }
        // Short coordinates are whole numbers; the others get a bump.
        let h = if coord.float {
            0.125 * (r.below(9) as f64)
        } else {
            r.below(3) as f64
        };
        for v in [a, h, b] {
            put(&mut out, enc, coord, v);
        }
        if extra_list {
            let k = r.below(3);
            put(&mut out, enc, u8t, k as f64);
            for _ in 0..k {
                put(
                    &mut out,
                    enc,
                    Ty {
                        name: "ushort",
                        size: 2,
                        float: false,
                    },
                    7.0,
                );
            }
        }
        if normals {
            for v in [0.0, 1.0, 0.0] {
                put(&mut out, enc, f32t, v);
            }
        }
        if uv.is_some() {
            put(&mut out, enc, f32t, a / side as f64);
            put(&mut out, enc, f32t, b / side as f64);
        }
        end_row(&mut out, enc);
    }
    let write_list = |out: &mut Vec<u8>, idx: &[i64]| {
        put(out, enc, count_ty, idx.len() as f64);
        for &i in idx {
            put(out, enc, index_ty, i as f64);
        }
        if face_extra {
            put(out, enc, u8t, 1.0);
        }
        end_row(out, enc);
    };
    if strips {
        // One strip per row of cells, restarted with -1 (signed index types only).
        let mut idx = Vec::new();
        for row in 0..side - 1 {
            for c in 0..side {
                idx.push((row * side + c) as i64);
                idx.push(((row + 1) * side + c) as i64);
            }
            if row + 2 < side {
                idx.push(if index_ty.name.starts_with('u') {
                    idx[idx.len() - 1]
                } else {
                    -1
                });
            }
        }
        write_list(&mut out, &idx);
    } else {
        for row in 0..side - 1 {
            for c in 0..side - 1 {
                let q = (row * side + c) as i64;
                let (a, b, cc, d) = (q, q + 1, q + 1 + side as i64, q + side as i64);
                if quads {
                    write_list(&mut out, &[a, b, cc, d]);
                } else {
                    write_list(&mut out, &[a, b, cc]);
                    write_list(&mut out, &[a, cc, d]);
                }
            }
        }
    }
    let needed = out.len();
    if element_after {
        put(&mut out, enc, u8t, 200.0);
        end_row(&mut out, enc);
    }
    (out, needed)
}

fn same(a: &(Mesh, MeshStats), b: &(Mesh, MeshStats)) -> bool {
    a.0.positions == b.0.positions
        && a.0.triangles == b.0.triangles
        && a.0.normals == b.0.normals
        && a.0.corner_uvs == b.0.corner_uvs
        && a.1 == b.1
}

#[test]
fn reads_what_the_ply_crate_reads() {
    let mut layouts = std::collections::BTreeSet::new();
    for seed in 0..300 {
        let (bytes, _) = generate(seed);
        let want = oracle(&bytes).unwrap_or_else(|| panic!("seed {seed}: the crate refuses it"));
        let got =
            load_bytes(&bytes, Format::Ply, None).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let got = (got.world_mesh(), got.stats);
        assert!(same(&got, &want), "seed {seed}: meshes differ");
        layouts.insert(String::from_utf8_lossy(&bytes[..bytes.len().min(40)]).to_string());
    }
    // Every encoding was generated.
    for e in ["ascii", "binary_little_endian", "binary_big_endian"] {
        assert!(layouts.iter().any(|l| l.contains(e)), "{e}");
    }
}

/// Cut anywhere, a file is refused with an error (never a panic) wherever the cut lies in the
/// data aokit needs; where both readers accept a cut file, they agree.
#[test]
fn truncated_files_are_refused_or_read_alike() {
    for seed in 0..40 {
        let (bytes, needed) = generate(seed);
        let header_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let step = (bytes.len() / 97).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            let part = &bytes[..cut];
            let got = load_bytes(part, Format::Ply, None);
            let binary = !bytes.starts_with(b"ply\nformat ascii");
            if cut < header_end || (binary && cut < needed) {
                assert!(
                    got.is_err(),
                    "seed {seed}: cut at {cut} of {} was read",
                    bytes.len()
                );
            }
            if let (Ok(g), Some(want)) = (&got, oracle(part)) {
                assert!(
                    same(&(g.world_mesh(), g.stats.clone()), &want),
                    "seed {seed} cut {cut}"
                );
            }
            if let Err(e) = got {
                assert!(!e.message.is_empty() && !e.message.contains('\n'), "{e}");
            }
        }
    }
}

/// Counts in the header that the body cannot hold are refused before anything is allocated.
#[test]
fn counts_beyond_the_body_are_refused() {
    for (header, what) in [
        ("element vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\n", "bytes"),
        ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\n", "more than the file holds"),
    ] {
        let mut f = format!("ply\nformat binary_little_endian 1.0\n{header}end_header\n").into_bytes();
        f.extend(std::iter::repeat_n(0u8, 36));
        // A face list of 4 billion entries.
        f.extend([0xff, 0xff, 0xff, 0xff]);
        let e = load_bytes(&f, Format::Ply, None).unwrap_err();
        assert!(e.message.contains(what), "{e}");
    }
}

/// The triangle limit of the BVH's leaf encoding (2^28 - 1), checked in release builds too: a
/// header declaring more faces is refused by that limit, before its bytes are looked at.
#[test]
fn more_faces_than_a_tree_indexes_are_refused() {
    let f = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 268435456\nproperty list uchar int vertex_indices\nend_header\n";
    let e = load_bytes(f, Format::Ply, None).unwrap_err();
    assert!(
        e.message
            .contains("268435456 faces: aokit handles at most 268435455"),
        "{e}"
    );
}

/// Header errors name the line and what is wrong with it; a row's errors name the entry.
#[test]
fn header_errors_name_the_line() {
    let e = load_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty fluffy x\nend_header\n",
        Format::Ply,
        None,
    )
    .unwrap_err();
    assert!(
        e.message.contains("line 4") && e.message.contains("fluffy"),
        "{e}"
    );
    let e = load_bytes(b"ply\nformat ascii 2.0\nend_header\n", Format::Ply, None).unwrap_err();
    assert!(e.message.contains("version 2.0"), "{e}");
    let e = load_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\n",
        Format::Ply,
        None,
    )
    .unwrap_err();
    assert!(e.message.contains("end_header"), "{e}");
    let src = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0 7\n0 1 0\n3 0 1 2\n";
    let e = load_bytes(src, Format::Ply, None).unwrap_err();
    assert!(
        e.message.contains("vertex 1") && e.message.contains("extra value '7'"),
        "{e}"
    );
    // A value that is not a number is shown short and escaped: the message stays one short line.
    let long = format!("{}\x1b", "9".repeat(500));
    let src = format!("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 {long}\n0\n");
    let e = load_bytes(src.as_bytes(), Format::Ply, None).unwrap_err();
    assert!(
        e.message.contains("is not a number") && e.message.len() < 200,
        "{e}"
    );
    assert!(!e.message.contains('\x1b'), "{e}");
}
