//! PLY reader: ascii, `binary_little_endian` and `binary_big_endian`, every scalar and list type
//! of the format (Turk's `char … double` and the sized `int8 … float64` names).
//!
//! Hand-written rather than through `ply-rs-bw` (which the tests keep as the oracle this reader
//! must agree with): that crate parses every element into an `IndexMap` of boxed properties,
//! which doubled a large mesh's peak memory and made its load several times slower (BENCHMARKS
//! "Scale"). Here the header is parsed first, every count is checked against the bytes that
//! remain before anything is allocated, and the body is read straight into the mesh's final
//! arrays.
//!
//! What is read: `vertex` (`x y z`, optional `nx ny nz`, texture coordinates as `s t`, `u v` or
//! `texture_u texture_v`, flipped in v), `face` (`vertex_indices` or `vertex_index`, polygons
//! fanned into triangles) and `tristrips` (Turk's strips, `-1` restarts). Other elements and
//! properties are skipped; elements after the last one needed are not read at all.

use crate::error::{Error, Result};
use crate::mesh::{Mesh, MeshStats};
use glam::{Vec2, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(name: &str) -> Option<Ty> {
        Some(match name {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Ty::F32 | Ty::F64)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Scalar(Ty),
    /// A count of the first type, then that many items of the second.
    List(Ty, Ty),
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

impl Element {
    /// The fewest body bytes one entry can take: its fixed-size scalars and list counts in a
    /// binary file, one character per value in an ascii one.
    fn min_entry_bytes(&self, encoding: Encoding) -> usize {
        self.properties
            .iter()
            .map(|p| match (encoding, p.kind) {
                (Encoding::Ascii, _) => 1,
                (_, Kind::Scalar(t)) | (_, Kind::List(t, _)) => t.size(),
            })
            .sum()
    }

    fn property(&self, name: &str) -> Option<usize> {
        self.properties.iter().position(|p| p.name == name)
    }
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Offset of the body in the file.
    body: usize,
}

impl Header {
    /// The index of the element named `name` (one at most: the parser refuses repeated names).
    fn position(&self, name: &str) -> Option<usize> {
        self.elements.iter().position(|e| e.name == name)
    }

    /// The entries the element named `name` declares, 0 without one.
    fn count(&self, name: &str) -> usize {
        self.position(name).map_or(0, |k| self.elements[k].count)
    }
}

/// The longest header line, and header, accepted: real headers are a few hundred bytes.
const MAX_HEADER: usize = 1 << 20;

fn parse_header(bytes: &[u8]) -> Result<Header> {
    let bad = |m: String| Error::format(format!("malformed PLY header: {m}"));
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        return Err(bad("the file does not start with 'ply'".into()));
    }
    let mut at = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_number = 0;
    loop {
        line_number += 1;
        let rest = &bytes[at..];
        let end = rest
            .iter()
            .take(MAX_HEADER)
            .position(|&b| b == b'\n')
            .ok_or_else(|| bad("no 'end_header' line".into()))?;
        at += end + 1;
        if at > MAX_HEADER {
            return Err(bad(format!("longer than {MAX_HEADER} bytes")));
        }
        let line = String::from_utf8_lossy(&rest[..end]);
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        let at_line = |m: &str| bad(format!("line {line_number}: {m}"));
        match words.as_slice() {
            ["ply"] if line_number == 1 => {}
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", name, version] => {
                if encoding.is_some() {
                    return Err(at_line("a second 'format' line"));
                }
                if !version.starts_with("1.") && *version != "1" {
                    return Err(at_line(&format!("format version {version} (1.0 is read)")));
                }
                encoding = Some(match *name {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    other => return Err(at_line(&format!("unknown format '{other}'"))),
                });
            }
            ["element", name, count] => {
                let count: usize = count
                    .parse()
                    .map_err(|_| at_line(&format!("element '{name}' has count '{count}'")))?;
                if elements.iter().any(|e| e.name == *name) {
                    return Err(at_line(&format!("element '{name}' is declared twice")));
                }
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let ty = |t: &str| {
                    Ty::parse(t).ok_or_else(|| at_line(&format!("unknown property type '{t}'")))
                };
                let kind = Kind::List(ty(count)?, ty(item)?);
                if let Kind::List(c, _) = kind {
                    if !c.is_integer() {
                        return Err(at_line(&format!(
                            "list '{name}' has a count of type {count}"
                        )));
                    }
                }
                push_property(&mut elements, name, kind).map_err(|m| at_line(&m))?;
            }
            ["property", ty, name] => {
                let t = Ty::parse(ty)
                    .ok_or_else(|| at_line(&format!("unknown property type '{ty}'")))?;
                push_property(&mut elements, name, Kind::Scalar(t)).map_err(|m| at_line(&m))?;
            }
            ["end_header"] => break,
            _ => {
                // Printable characters only: a binary file's bytes would garble the terminal.
                let shown: String = line
                    .chars()
                    .take(60)
                    .map(|c| {
                        if c.is_control() || c == '\u{fffd}' {
                            '?'
                        } else {
                            c
                        }
                    })
                    .collect();
                return Err(at_line(&format!("cannot read '{shown}'")));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| bad("no 'format' line".into()))?;
    Ok(Header {
        encoding,
        elements,
        body: at,
    })
}

fn push_property(
    elements: &mut [Element],
    name: &str,
    kind: Kind,
) -> std::result::Result<(), String> {
    let element = elements
        .last_mut()
        .ok_or_else(|| format!("property '{name}' before any element"))?;
    if element.property(name).is_some() {
        return Err(format!(
            "property '{name}' of element '{}' is declared twice",
            element.name
        ));
    }
    element.properties.push(Property {
        name: name.to_string(),
        kind,
    });
    Ok(())
}

/// The body, read value by value in either encoding.
struct Body<'a> {
    bytes: &'a [u8],
    at: usize,
    encoding: Encoding,
    /// The element and entry being read, for error messages.
    place: (&'a str, usize),
}

impl<'a> Body<'a> {
    fn error(&self, m: &str) -> Error {
        Error::format(format!(
            "malformed PLY: {} {}: {m}",
            self.place.0, self.place.1
        ))
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }

    /// One binary value's bytes, in the file's byte order turned to native little-endian.
    #[inline(always)]
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        let Some(b) = self.bytes.get(self.at..self.at + N) else {
            return Err(self.error("the file ends inside it"));
        };
        self.at += N;
        let mut a: [u8; N] = b.try_into().expect("N bytes");
        if self.encoding == Encoding::Big {
            a.reverse();
        }
        Ok(a)
    }

    /// The next ascii token of the current line; `None` at the line's end.
    fn token(&mut self) -> Option<&'a str> {
        let b = self.bytes;
        while self.at < b.len() && matches!(b[self.at], b' ' | b'\t' | b'\r') {
            self.at += 1;
        }
        let start = self.at;
        while self.at < b.len() && !b[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
        if start == self.at {
            return None;
        }
        std::str::from_utf8(&b[start..self.at]).ok().or(Some("?"))
    }

    /// Starts an entry: in ascii, skips blank lines.
    fn begin(&mut self, element: &'a str, entry: usize) {
        self.place = (element, entry);
        if self.encoding == Encoding::Ascii {
            while self.at < self.bytes.len() && self.bytes[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
        }
    }

    /// Ends an entry: in ascii, nothing but its line's end may follow.
    fn end(&mut self) -> Result<()> {
        if self.encoding == Encoding::Ascii {
            if let Some(t) = self.token() {
                return Err(self.error(&format!("an extra value {} on its line", shown(t))));
            }
        }
        Ok(())
    }

    fn ascii_token(&mut self) -> Result<&'a str> {
        self.token()
            .ok_or_else(|| self.error("its line ends before all its values"))
    }

    /// One value as a float (any type).
    #[inline(always)]
    fn float(&mut self, ty: Ty) -> Result<f64> {
        Ok(match (self.encoding, ty) {
            (Encoding::Ascii, t) if t.is_integer() => self.integer(t)? as f64,
            (Encoding::Ascii, _) => {
                let t = self.ascii_token()?;
                t.parse::<f64>()
                    .map_err(|_| self.error(&format!("{} is not a number", shown(t))))?
            }
            (_, Ty::F32) => f32::from_le_bytes(self.take()?) as f64,
            (_, Ty::F64) => f64::from_le_bytes(self.take()?),
            (_, t) => self.integer(t)? as f64,
        })
    }

    /// One value of an integer type.
    #[inline(always)]
    fn integer(&mut self, ty: Ty) -> Result<i64> {
        if self.encoding == Encoding::Ascii {
            let t = self.ascii_token()?;
            let v: i64 = t
                .parse()
                .map_err(|_| self.error(&format!("{} is not an integer", shown(t))))?;
            let (lo, hi) = match ty {
                Ty::I8 => (i8::MIN as i64, i8::MAX as i64),
                Ty::U8 => (0, u8::MAX as i64),
                Ty::I16 => (i16::MIN as i64, i16::MAX as i64),
                Ty::U16 => (0, u16::MAX as i64),
                Ty::I32 => (i32::MIN as i64, i32::MAX as i64),
                Ty::U32 => (0, u32::MAX as i64),
                Ty::F32 | Ty::F64 => unreachable!("integer() is called for integer types"),
            };
            if !(lo..=hi).contains(&v) {
                return Err(self.error(&format!("{v} does not fit its type")));
            }
            return Ok(v);
        }
        Ok(match ty {
            Ty::I8 => i8::from_le_bytes(self.take()?) as i64,
            Ty::U8 => u8::from_le_bytes(self.take()?) as i64,
            Ty::I16 => i16::from_le_bytes(self.take()?) as i64,
            Ty::U16 => u16::from_le_bytes(self.take()?) as i64,
            Ty::I32 => i32::from_le_bytes(self.take()?) as i64,
            Ty::U32 => u32::from_le_bytes(self.take()?) as i64,
            Ty::F32 | Ty::F64 => unreachable!("integer() is called for integer types"),
        })
    }

    /// A list's count, checked against the bytes left for its items.
    fn list_count(&mut self, count: Ty, item: Ty) -> Result<usize> {
        let n = self.integer(count)?;
        let min = if self.encoding == Encoding::Ascii {
            1
        } else {
            item.size()
        };
        if n < 0 || (n as usize).saturating_mul(min) > self.remaining() {
            return Err(self.error(&format!("a list of {n} items, more than the file holds")));
        }
        Ok(n as usize)
    }

    fn skip(&mut self, kind: Kind) -> Result<()> {
        match kind {
            Kind::Scalar(t) => self.skip_values(t, 1),
            Kind::List(c, t) => {
                let n = self.list_count(c, t)?;
                self.skip_values(t, n)
            }
        }
    }

    fn skip_values(&mut self, ty: Ty, n: usize) -> Result<()> {
        if self.encoding == Encoding::Ascii {
            for _ in 0..n {
                self.ascii_token()?;
            }
        } else {
            let bytes = n * ty.size(); // n was checked against the bytes left
            if bytes > self.remaining() {
                return Err(self.error("the file ends inside it"));
            }
            self.at += bytes;
        }
        Ok(())
    }

    /// Reads a list of integers into `out` (cleared first).
    fn index_list(&mut self, count: Ty, item: Ty, list: &str, out: &mut Vec<i64>) -> Result<()> {
        if !item.is_integer() {
            return Err(self.error(&format!("'{list}' is not a list of integers")));
        }
        let n = self.list_count(count, item)?;
        out.clear();
        for _ in 0..n {
            out.push(self.integer(item)?);
        }
        Ok(())
    }

    /// Skips a whole element.
    fn skip_element(&mut self, element: &'a Element) -> Result<()> {
        let scalars_only = element
            .properties
            .iter()
            .all(|p| matches!(p.kind, Kind::Scalar(_)));
        if self.encoding != Encoding::Ascii && scalars_only {
            // Every entry has the same size: skipped at once.
            let row = element.min_entry_bytes(self.encoding);
            self.place = (&element.name, 0);
            let bytes = row.saturating_mul(element.count);
            if bytes > self.remaining() {
                return Err(self.error("the file ends inside the element"));
            }
            self.at += bytes;
            return Ok(());
        }
        for i in 0..element.count {
            self.begin(&element.name, i);
            for p in &element.properties {
                self.skip(p.kind)?;
            }
            self.end()?;
        }
        Ok(())
    }
}

/// A token of the file for an error message: quoted, escaped, at most 32 characters.
fn shown(token: &str) -> String {
    let mut s: String = token.chars().take(32).collect();
    if s.len() < token.len() {
        s.push('…');
    }
    format!("'{}'", s.escape_debug())
}

/// Where each vertex property goes: x y z, nx ny nz, u v.
const SLOTS: usize = 8;

/// The faces and strips a PLY file's header declares, read from the header alone, for
/// estimating a job's memory before the body is read.
pub(super) fn declared_faces(bytes: &[u8]) -> Result<usize> {
    let header = parse_header(bytes)?;
    Ok(header.count("face") + header.count("tristrips"))
}

pub(super) fn read_ply(bytes: &[u8]) -> Result<(Mesh, MeshStats)> {
    let header = parse_header(bytes)?;
    let mut body = Body {
        bytes,
        at: header.body,
        encoding: header.encoding,
        place: ("header", 0),
    };
    let faces = header.count("face");
    if faces > crate::raytrace::MAX_TRIANGLES {
        return Err(Error::format(format!(
            "{faces} faces: aokit handles at most {}",
            crate::raytrace::MAX_TRIANGLES
        )));
    }
    let least = header.elements.iter().fold(0usize, |sum, e| {
        sum.saturating_add(e.count.saturating_mul(e.min_entry_bytes(header.encoding)))
    });
    if least > body.remaining() {
        return Err(Error::format(format!(
            "malformed PLY: the header's element counts need at least {least} bytes, the body has {}",
            body.remaining()
        )));
    }
    let vertex = header
        .position("vertex")
        .ok_or_else(|| Error::format("no 'vertex' element"))?;
    let (face, strips) = (header.position("face"), header.position("tristrips"));
    // Elements after the last one needed are not read.
    let last = [face, strips]
        .into_iter()
        .flatten()
        .fold(vertex, usize::max);

    let mut positions = Vec::new();
    let mut normals = None;
    let mut uvs = None;
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut stats = MeshStats::default();
    let mut scratch = Vec::new();
    for (k, element) in header.elements.iter().enumerate().take(last + 1) {
        if k == vertex {
            (positions, normals, uvs) = read_vertices(&mut body, element)?;
        } else if Some(k) == face || Some(k) == strips {
            let Some(list) = element
                .property("vertex_indices")
                .or_else(|| element.property("vertex_index"))
            else {
                return Err(Error::format(format!(
                    "{} 0 has no 'vertex_indices' list",
                    element.name
                )));
            };
            let Kind::List(count, item) = element.properties[list].kind else {
                return Err(Error::format(format!(
                    "{} 0: '{}' is not a list of integers",
                    element.name, element.properties[list].name
                )));
            };
            let name = &element.properties[list].name;
            // Most faces are triangles: one per entry is the usual size.
            triangles.reserve(element.count);
            for i in 0..element.count {
                body.begin(&element.name, i);
                for (p, property) in element.properties.iter().enumerate() {
                    if p == list {
                        body.index_list(count, item, name, &mut scratch)?;
                    } else {
                        body.skip(property.kind)?;
                    }
                }
                body.end()?;
                if Some(k) == face {
                    face_triangles(&scratch, i, &mut triangles, &mut stats)?;
                } else {
                    strip_triangles(&scratch, i, &mut triangles)?;
                }
            }
        } else {
            body.skip_element(element)?;
        }
    }
    if header.count("face") == 0 && header.count("tristrips") == 0 {
        // Name what the file does hold, so an unsupported face element is not just "no faces".
        let others: Vec<_> = header
            .elements
            .iter()
            .filter(|e| e.name != "vertex" && e.count > 0)
            .map(|e| format!("{} ({})", e.name, e.count))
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
    let (mesh, mut s) = Mesh::from_parts(positions, triangles, normals, uvs)?;
    s.polygons_triangulated = stats.polygons_triangulated;
    Ok((mesh, s))
}

type Vertices = (Vec<Vec3>, Option<Vec<Vec3>>, Option<Vec<Vec2>>);

fn read_vertices<'a>(body: &mut Body<'a>, element: &'a Element) -> Result<Vertices> {
    let scalar = |name: &str| {
        element
            .property(name)
            .filter(|&p| matches!(element.properties[p].kind, Kind::Scalar(_)))
    };
    let mut slot_of = vec![None; element.properties.len()];
    for (slot, name) in ["x", "y", "z"].into_iter().enumerate() {
        let p = scalar(name)
            .ok_or_else(|| Error::format(format!("vertex 0 has no scalar property '{name}'")))?;
        slot_of[p] = Some(slot);
    }
    let normal = ["nx", "ny", "nz"].map(scalar);
    let has_normals = normal.iter().all(Option::is_some);
    if has_normals {
        for (k, p) in normal.into_iter().flatten().enumerate() {
            slot_of[p] = Some(3 + k);
        }
    }
    let uv_keys = [("s", "t"), ("u", "v"), ("texture_u", "texture_v")];
    let uv = uv_keys
        .iter()
        .find_map(|(u, v)| Some((scalar(u)?, scalar(v)?)));
    if let Some((u, v)) = uv {
        slot_of[u] = Some(6);
        slot_of[v] = Some(7);
    }
    let n = element.count;
    let mut positions = Vec::with_capacity(n);
    let mut normals = has_normals.then(|| Vec::with_capacity(n));
    let mut uvs = uv.map(|_| Vec::with_capacity(n));
    let mut values = [0f64; SLOTS];
    for i in 0..n {
        body.begin(&element.name, i);
        for (property, slot) in element.properties.iter().zip(&slot_of) {
            match (slot, property.kind) {
                (Some(s), Kind::Scalar(t)) => values[*s] = body.float(t)?,
                (_, kind) => body.skip(kind)?,
            }
        }
        body.end()?;
        let v = |k: usize| values[k] as f32;
        positions.push(Vec3::new(v(0), v(1), v(2)));
        if let Some(n) = normals.as_mut() {
            n.push(Vec3::new(v(3), v(4), v(5)));
        }
        if let Some(t) = uvs.as_mut() {
            // Flipped in v: PLY tools use OpenGL's bottom-left origin, aokit glTF's.
            t.push(Vec2::new(v(6), 1.0 - v(7)));
        }
    }
    Ok((positions, normals, uvs))
}

/// Fans face `f`'s polygon into triangles.
fn face_triangles(
    idx: &[i64],
    f: usize,
    out: &mut Vec<[u32; 3]>,
    stats: &mut MeshStats,
) -> Result<()> {
    if idx.len() < 3 {
        return Err(Error::format(format!(
            "face {f} has {} corners, needs at least 3 (or the header's element counts do not match the body)",
            idx.len()
        )));
    }
    let index = |i: i64| {
        u32::try_from(i).map_err(|_| Error::format(format!("face {f} has a negative index {i}")))
    };
    let first = index(idx[0])?;
    let mut previous = index(idx[1])?;
    for &i in &idx[2..] {
        let next = index(i)?;
        out.push([first, previous, next]);
        previous = next;
    }
    if idx.len() > 3 {
        stats.polygons_triangulated += 1;
    }
    Ok(())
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
