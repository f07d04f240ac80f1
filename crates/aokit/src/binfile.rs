//! aokit's own binary files — precomputed occluders, pose models, per-pose reference caches —
//! share one framing: an 8-byte magic, a little-endian u32 version, the body, and an FNV-1a
//! checksum (u64) of everything before it. [`open`] checks all of that once, so a wrong magic or
//! version, a short file and a damaged one are told apart the same way for every kind; the body
//! is read with a [`ByteReader`] that refuses to run past the checksum.
//!
//! Body pieces: u32 counts, length-prefixed UTF-8 strings and f32 lists, and quantized lists
//! (count, f32 min, f32 max, then each value as a u8 or u16 level between them, or a raw f32).

use crate::error::{Error, Result};
use std::path::Path;

/// Reads one of aokit's files whole, after checking it is a regular file: a path naming a
/// device (`/dev/zero`), a FIFO or a folder would otherwise be read until memory runs out, hang,
/// or fail with a confusing message.
pub fn read_regular(path: &Path) -> Result<Vec<u8>> {
    check_regular(path)?;
    std::fs::read(path).map_err(|e| Error::io(path, &e))
}

/// Refuses a path that is not a regular file (symbolic links are followed).
pub fn check_regular(path: &Path) -> Result<()> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, &e))?;
    if !meta.is_file() {
        return Err(Error::format("not a regular file (a folder, device or FIFO)").with_path(path));
    }
    Ok(())
}

/// A 64-bit FNV-1a hash.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_extend(0xcbf2_9ce4_8422_2325, bytes)
}

/// Continues an FNV-1a hash `h` over `bytes`.
pub fn fnv1a_extend(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A new file's bytes: the magic and the version.
pub fn begin(magic: &[u8; 8], version: u32) -> Vec<u8> {
    let mut b = magic.to_vec();
    put_u32(&mut b, version);
    b
}

/// Appends the checksum of everything so far.
pub fn seal(mut b: Vec<u8>) -> Vec<u8> {
    let sum = fnv1a(&b);
    b.extend_from_slice(&sum.to_le_bytes());
    b
}

/// Checks a file's magic, version and checksum (`what` names the kind in messages, as in "aokit
/// pose model") and returns a reader of its body.
pub fn open<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    what: &str,
    version: u32,
) -> Result<ByteReader<'a>> {
    if bytes.len() < 8 || &bytes[..8] != magic {
        return Err(Error::format(format!(
            "not an {what} (no {} magic)",
            String::from_utf8_lossy(magic)
        )));
    }
    let mut r = ByteReader {
        bytes,
        at: 8,
        end: bytes.len(),
    };
    let found = r.u32()?;
    if found != version {
        return Err(Error::format(format!(
            "{what} version {found}; this aokit reads version {version}"
        )));
    }
    if bytes.len() < 20 {
        return Err(Error::format("file ends early (truncated)"));
    }
    r.end = bytes.len() - 8;
    let mut sum = [0u8; 8];
    sum.copy_from_slice(&bytes[r.end..]);
    let sum = u64::from_le_bytes(sum);
    if fnv1a(&bytes[..r.end]) != sum {
        return Err(Error::format(
            "checksum mismatch (the file is truncated or damaged)",
        ));
    }
    Ok(r)
}

pub fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}

/// Appends a count as a u32.
pub fn put_count(b: &mut Vec<u8>, v: usize) {
    put_u32(b, v as u32);
}

/// Appends a length-prefixed UTF-8 string.
pub fn put_str(b: &mut Vec<u8>, s: &str) {
    put_count(b, s.len());
    b.extend_from_slice(s.as_bytes());
}

/// Appends a length-prefixed list of f32.
pub fn put_f32s(b: &mut Vec<u8>, v: &[f32]) {
    put_count(b, v.len());
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

/// Appends a length-prefixed run of bytes.
pub fn put_bytes(b: &mut Vec<u8>, v: &[u8]) {
    put_count(b, v.len());
    b.extend_from_slice(v);
}

/// The smallest and largest of `values` ((0, 0) when there are none).
pub fn range(values: &[f32]) -> (f32, f32) {
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (0.0, 0.0)
    }
}

/// The nearest of `levels + 1` evenly spaced levels from `lo` to `hi` for `v`, as its index.
fn level(v: f32, lo: f32, hi: f32, levels: f32) -> f32 {
    if hi > lo {
        ((v - lo) / (hi - lo) * levels).round()
    } else {
        0.0
    }
}

fn levels(bits: u8) -> f32 {
    ((1u32 << bits) - 1) as f32
}

/// Rounds `values` to what `bits`-bit quantization over their range keeps (the values a file
/// stores and a reader gets back); 32 bits keeps them. Returns the range.
pub fn quantize_in_place(values: &mut [f32], bits: u8) -> (f32, f32) {
    let (lo, hi) = range(values);
    if bits < 32 && hi > lo {
        let n = levels(bits);
        for v in values.iter_mut() {
            *v = lo + level(*v, lo, hi, n) / n * (hi - lo);
        }
    }
    (lo, hi)
}

/// Appends `v` quantized to `bits` (8, 16, or 32 = raw f32) over its range: count, min, max,
/// values.
pub fn put_quantized(b: &mut Vec<u8>, v: &[f32], bits: u8) {
    let (lo, hi) = range(v);
    put_count(b, v.len());
    b.extend_from_slice(&lo.to_le_bytes());
    b.extend_from_slice(&hi.to_le_bytes());
    for &x in v {
        match bits {
            8 => b.push(level(x, lo, hi, levels(8)) as u8),
            16 => b.extend_from_slice(&(level(x, lo, hi, levels(16)) as u16).to_le_bytes()),
            _ => b.extend_from_slice(&x.to_le_bytes()),
        }
    }
}

/// Reads the body of a file opened by [`open`], refusing to run past its end.
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
    end: usize,
}

impl<'a> ByteReader<'a> {
    /// Bytes left before the checksum.
    pub fn remaining(&self) -> usize {
        self.end - self.at
    }
    pub fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.remaining() < n {
            return Err(Error::format("file ends early (truncated)"));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    /// The next `N` bytes as an array.
    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.array::<1>()?[0])
    }
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    /// A u32 count. It sizes nothing by itself: to allocate or loop by it, use
    /// [`ByteReader::count_of`].
    pub fn count(&mut self) -> Result<usize> {
        Ok(self.u32()? as usize)
    }
    /// A u32 count of items that take at least `min_bytes` each in the rest of the file,
    /// refused when the bytes left cannot hold that many (`what` names them in the message):
    /// a forged count can then never size an allocation or a loop beyond the file.
    pub fn count_of(&mut self, min_bytes: usize, what: &str) -> Result<usize> {
        let n = self.count()?;
        let left = self.remaining();
        match n.checked_mul(min_bytes) {
            Some(need) if need <= left => Ok(n),
            _ => Err(Error::format(format!(
                "{n} {what} of at least {min_bytes} bytes each, but only {left} bytes remain"
            ))),
        }
    }
    pub fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array()?))
    }
    /// An f32 that must be finite (`what` names it in the message).
    pub fn finite_f32(&mut self, what: &str) -> Result<f32> {
        let x = self.f32()?;
        if !x.is_finite() {
            return Err(Error::format(format!("{what} is not finite")));
        }
        Ok(x)
    }
    pub fn string(&mut self) -> Result<String> {
        let n = self.count()?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| Error::format("bad string"))
    }
    /// A length-prefixed run of bytes.
    pub fn byte_run(&mut self) -> Result<&'a [u8]> {
        let n = self.count()?;
        self.take(n)
    }
    /// A length-prefixed list of f32, all finite.
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.count()?;
        // `take` checks the bytes exist before anything is allocated.
        let raw = self.take(
            n.checked_mul(4)
                .ok_or_else(|| Error::format("bad length"))?,
        )?;
        let v: Vec<f32> = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::format("a stored value is not finite"));
        }
        Ok(v)
    }
    /// A list written by [`put_quantized`] with `bits` (8, 16 or 32), all finite.
    pub fn quantized(&mut self, bits: u8) -> Result<Vec<f32>> {
        if !matches!(bits, 8 | 16 | 32) {
            return Err(Error::format(format!(
                "{bits} bits per value is not 8, 16 or 32"
            )));
        }
        let n = self.count()?;
        let (lo, hi) = (self.f32()?, self.f32()?);
        // The writer stores the list's own range: finite and ordered. Refusing anything else
        // keeps every decoded level between lo and hi.
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(Error::format(format!(
                "a quantized list's range [{lo}, {hi}] is not a finite interval"
            )));
        }
        let per = bits as usize / 8;
        let raw = self.take(
            n.checked_mul(per)
                .ok_or_else(|| Error::format("bad length"))?,
        )?;
        let v: Vec<f32> = match bits {
            8 => raw
                .iter()
                .map(|&q| lo + q as f32 / levels(8) * (hi - lo))
                .collect(),
            16 => raw
                .chunks_exact(2)
                .map(|q| lo + u16::from_le_bytes([q[0], q[1]]) as f32 / levels(16) * (hi - lo))
                .collect(),
            _ => raw
                .chunks_exact(4)
                .map(|q| f32::from_le_bytes([q[0], q[1], q[2], q[3]]))
                .collect(),
        };
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::format("a stored value is not finite"));
        }
        Ok(v)
    }
    /// Refuses bytes left over after the body (`what`: after what, for the message).
    pub fn finish(&self, what: &str) -> Result<()> {
        if self.at != self.end {
            return Err(Error::format(format!("unexpected bytes after {what}")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_error_is_half_a_step() {
        let orig: Vec<f32> = (0..1000).map(|i| i as f32 / 999.0).collect();
        for bits in [8u8, 16] {
            let mut q = orig.clone();
            quantize_in_place(&mut q, bits);
            let step = 1.0 / ((1u32 << bits) - 1) as f32;
            let worst = q
                .iter()
                .zip(&orig)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(
                worst <= 0.5 * step + 1e-6 && worst > 0.25 * step,
                "{bits}: {worst}"
            );
        }
    }

    #[test]
    fn quantized_lists_read_back_what_quantize_in_place_keeps() {
        for bits in [8u8, 16, 32] {
            let mut v: Vec<f32> = (0..50).map(|i| (i as f32 * 0.7).cos() * 3.0).collect();
            quantize_in_place(&mut v, bits);
            let mut b = begin(b"TESTFILE", 3);
            put_quantized(&mut b, &v, bits);
            let b = seal(b);
            let mut r = open(&b, b"TESTFILE", "test file", 3).unwrap();
            assert_eq!(r.quantized(bits).unwrap(), v, "{bits} bits");
            r.finish("the list").unwrap();
        }
    }

    #[test]
    fn framing_errors_are_told_apart() {
        let good = seal(begin(b"TESTFILE", 3));
        let msg = |b: &[u8]| open(b, b"TESTFILE", "test file", 3).err().unwrap().message;
        assert!(msg(b"OTHERFIL....").contains("not an test file (no TESTFILE magic)"));
        assert!(msg(&seal(begin(b"TESTFILE", 4))).contains("test file version 4"));
        assert!(msg(&good[..15]).contains("truncated"));
        let mut bad = good.clone();
        bad[13] ^= 1;
        assert!(msg(&bad).contains("checksum"));
    }

    #[test]
    fn counts_the_bytes_cannot_back_are_refused() {
        let mut b = begin(b"TESTFILE", 3);
        put_u32(&mut b, u32::MAX);
        b.extend_from_slice(&[0; 16]);
        let b = seal(b);
        let mut r = open(&b, b"TESTFILE", "test file", 3).unwrap();
        let e = r.count_of(8, "poses").unwrap_err().message;
        assert!(
            e.contains("4294967295 poses") && e.contains("only 16 bytes remain"),
            "{e}"
        );
        let mut r = open(&b, b"TESTFILE", "test file", 3).unwrap();
        // A bare count is only a number: it is `count_of` that ties it to the bytes.
        assert_eq!(r.count().unwrap(), u32::MAX as usize);
    }

    #[test]
    fn quantized_lists_with_bad_bits_or_ranges_are_refused() {
        let mut b = begin(b"TESTFILE", 3);
        put_quantized(&mut b, &[1.0, 2.0, 3.0], 8);
        let b = seal(b);
        for bits in [0u8, 1, 24, 64] {
            let mut r = open(&b, b"TESTFILE", "test file", 3).unwrap();
            let e = r.quantized(bits).unwrap_err().message;
            assert!(e.contains("not 8, 16 or 32"), "{bits}: {e}");
        }
        // A range read back upside down or not finite.
        for (lo, hi) in [(2.0f32, 1.0f32), (f32::NAN, 1.0), (0.0, f32::INFINITY)] {
            let mut b = begin(b"TESTFILE", 3);
            put_u32(&mut b, 1);
            b.extend_from_slice(&lo.to_le_bytes());
            b.extend_from_slice(&hi.to_le_bytes());
            b.push(7);
            let b = seal(b);
            let mut r = open(&b, b"TESTFILE", "test file", 3).unwrap();
            let e = r.quantized(8).unwrap_err().message;
            assert!(e.contains("not a finite interval"), "{lo} {hi}: {e}");
        }
    }

    #[test]
    fn only_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_regular(dir.path()).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = read_regular(Path::new("/dev/zero"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("/dev/zero: not a regular file"), "{e}");
        }
        let f = dir.path().join("x.bin");
        std::fs::write(&f, b"abc").unwrap();
        assert_eq!(read_regular(&f).unwrap(), b"abc");
    }
}
