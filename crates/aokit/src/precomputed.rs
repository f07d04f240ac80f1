//! The versioned file of one rigid occluder's precomputed data (`aokit precompute`), which
//! scene files name under `precomputed` and the object-space methods load instead of
//! precomputing.
//!
//! # File format (`aokit precompute`)
//!
//! Little-endian binary: the magic `AOKITOCC`, format version (u32), kind (u8: 1 fields,
//! 2 grid), bits per stored value (u8: 8, 16 or 32), two reserved bytes, the fingerprint of the
//! mesh it was built for (u64), the build parameters as a JSON object (u32 length + UTF-8), the
//! header floats (u32 count + f32s: grid origin, voxel size and so on), then the channels (u32
//! count; each: u32 length, f32 min, f32 max, then the values quantized linearly between min
//! and max — u8, u16 or f32), and last an FNV-1a checksum (u64) of everything before it. A
//! wrong magic, version or kind, a short file and a checksum mismatch are each refused with a
//! one-line error naming the file.

use crate::binfile;
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// What kind of data an occluder file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OccluderKind {
    Fields = 1,
    Grid = 2,
}

impl OccluderKind {
    pub fn name(self) -> &'static str {
        match self {
            OccluderKind::Fields => "fields",
            OccluderKind::Grid => "grid",
        }
    }
}

/// One occluder's precomputed data as stored in a file.
#[derive(Debug, Clone, PartialEq)]
pub struct OccluderFile {
    pub kind: OccluderKind,
    pub bits: u8,
    pub fingerprint: u64,
    /// The parameters it was built with.
    pub params: BTreeMap<String, String>,
    pub header: Vec<f32>,
    /// Values per channel, already quantized to `bits` (see [`crate::binfile::quantize_in_place`]).
    pub channels: Vec<Vec<f32>>,
}

const MAGIC: &[u8; 8] = b"AOKITOCC";
/// The occluder-file version this aokit reads and writes.
pub const FILE_VERSION: u32 = 1;

impl OccluderFile {
    /// Bytes of the stored values (what the method keeps per occluder at run time).
    pub fn payload_bytes(&self) -> usize {
        let per = self.bits as usize / 8;
        self.channels.iter().map(|c| c.len() * per).sum()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = binfile::begin(MAGIC, FILE_VERSION);
        b.reserve(self.payload_bytes() + 256);
        b.push(self.kind as u8);
        b.push(self.bits);
        b.extend_from_slice(&[0, 0]);
        b.extend_from_slice(&self.fingerprint.to_le_bytes());
        let json = serde_json::to_string(&self.params).expect("string map serializes");
        binfile::put_str(&mut b, &json);
        binfile::put_f32s(&mut b, &self.header);
        binfile::put_count(&mut b, self.channels.len());
        for c in &self.channels {
            binfile::put_quantized(&mut b, c, self.bits);
        }
        binfile::seal(b)
    }

    /// Parses a file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<OccluderFile> {
        let mut r = binfile::open(bytes, MAGIC, "aokit occluder file", FILE_VERSION)?;
        let kind = match r.u8()? {
            1 => OccluderKind::Fields,
            2 => OccluderKind::Grid,
            k => return Err(Error::format(format!("unknown occluder kind {k}"))),
        };
        let bits = r.u8()?;
        if !matches!(bits, 8 | 16 | 32) {
            return Err(Error::format(format!(
                "{bits} bits per value is not 8, 16 or 32"
            )));
        }
        r.take(2)?;
        let fingerprint = r.u64()?;
        let params: BTreeMap<String, String> = serde_json::from_str(&r.string()?)
            .map_err(|e| Error::format(format!("parameters: {e}")))?;
        let header = r.f32s()?;
        // Each channel holds at least its count and range (12 bytes).
        let channel_count = r.count_of(12, "channels")?;
        let channels = (0..channel_count)
            .map(|_| r.quantized(bits))
            .collect::<Result<_>>()?;
        r.finish("the last channel")?;
        Ok(OccluderFile {
            kind,
            bits,
            fingerprint,
            params,
            header,
            channels,
        })
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes();
        crate::mesh::io::write_atomic(path, |w| w.write_all(&bytes))
    }

    /// Reads a file, of kind `expect` when given, built for the mesh with fingerprint `mesh`
    /// when given.
    pub fn read(
        path: &Path,
        expect: Option<OccluderKind>,
        mesh: Option<u64>,
    ) -> Result<OccluderFile> {
        let bytes = binfile::read_regular(path)?;
        let file = OccluderFile::from_bytes(&bytes).map_err(|e| e.with_path(path))?;
        if let Some(k) = expect {
            if k != file.kind {
                return Err(Error::format(format!(
                    "holds {} data, not {}",
                    file.kind.name(),
                    k.name()
                ))
                .with_path(path));
            }
        }
        if let Some(m) = mesh {
            if m != file.fingerprint {
                return Err(Error::format(format!(
                    "precomputed for another mesh (fingerprint {:016x}, this mesh {m:016x})",
                    file.fingerprint
                ))
                .with_path(path));
            }
        }
        Ok(file)
    }

    /// A build parameter, parsed.
    pub fn param<T: std::str::FromStr>(&self, name: &str) -> Result<T> {
        let s = self.params.get(name).ok_or_else(|| {
            Error::format(format!(
                "{} data without the parameter '{name}'",
                self.kind.name()
            ))
        })?;
        s.parse()
            .map_err(|_| Error::format(format!("parameter '{name}' = '{s}' is malformed")))
    }

    /// A build parameter, parsed, or `default` when the file does not hold it (files written
    /// before the parameter existed).
    pub fn param_or<T: std::str::FromStr>(&self, name: &str, default: T) -> Result<T> {
        if self.params.contains_key(name) {
            self.param(name)
        } else {
            Ok(default)
        }
    }

    /// Checks the header and channel sizes a loader expects.
    pub fn expect_shape(&self, header: usize, channels: &[usize]) -> Result<()> {
        let got: Vec<usize> = self.channels.iter().map(Vec::len).collect();
        if self.header.len() != header || got != channels {
            return Err(Error::format(format!(
                "{} data of the wrong shape ({} header values, channels {:?}; expected {header}, {:?})",
                self.kind.name(),
                self.header.len(),
                got,
                channels
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::binfile::quantize_in_place;

    fn sample() -> OccluderFile {
        let mut a: Vec<f32> = (0..100).map(|i| (i as f32 * 0.37).sin()).collect();
        let range = quantize_in_place(&mut a, 16);
        assert!(range.0 < -0.99 && range.1 > 0.99);
        OccluderFile {
            kind: OccluderKind::Grid,
            bits: 16,
            fingerprint: 0x1234_5678_9abc_def0,
            params: BTreeMap::from([("resolution".into(), "32".into())]),
            header: vec![1.0, -2.5, 3.0],
            channels: vec![a, vec![0.5; 7]],
        }
    }

    #[test]
    fn round_trip_keeps_every_value() {
        for bits in [8u8, 16, 32] {
            let mut f = sample();
            f.bits = bits;
            for c in &mut f.channels {
                quantize_in_place(c, bits);
            }
            let back = OccluderFile::from_bytes(&f.to_bytes()).unwrap();
            assert_eq!(back.params, f.params);
            assert_eq!(back.header, f.header);
            for (x, y) in back.channels.iter().zip(&f.channels) {
                for (a, b) in x.iter().zip(y) {
                    assert!((a - b).abs() < 1e-6, "{bits} bits: {a} vs {b}");
                }
            }
            assert_eq!(f.payload_bytes(), 107 * bits as usize / 8);
        }
    }

    #[test]
    fn bad_files_are_refused() {
        let good = sample().to_bytes();
        let msg = |b: &[u8]| OccluderFile::from_bytes(b).unwrap_err().message;
        assert!(msg(&good[..good.len() - 1]).contains("checksum"));
        assert!(msg(&good[..20]).contains("truncated"));
        assert!(msg(b"hello world").contains("magic"));
        let mut v2 = good.clone();
        v2[8] = 2;
        assert!(msg(&v2).contains("version 2"));
        let mut flipped = good.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x40;
        assert!(msg(&flipped).contains("checksum"));
        let dir = std::env::temp_dir().join(format!("aokit-occ-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.aogrid");
        sample().write(&path).unwrap();
        let e = OccluderFile::read(&path, Some(OccluderKind::Fields), None).unwrap_err();
        assert!(
            e.to_string()
                .contains("x.aogrid: holds grid data, not fields"),
            "{e}"
        );
        let e = OccluderFile::read(&path, None, Some(7)).unwrap_err();
        assert!(e.to_string().contains("another mesh"), "{e}");
        assert!(
            OccluderFile::read(&path, Some(OccluderKind::Grid), Some(0x1234_5678_9abc_def0))
                .is_ok()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn forged_counts_and_paths_are_refused() {
        // A channel count the bytes cannot back, under a recomputed checksum.
        let mut f = sample();
        f.channels.clear();
        let mut b = f.to_bytes();
        b.truncate(b.len() - 8);
        let n = b.len() - 4;
        b[n..].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = OccluderFile::from_bytes(&binfile::seal(b))
            .unwrap_err()
            .message;
        assert!(e.contains("4294967295 channels"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = OccluderFile::read(dir.path(), None, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}
