//! A mutation fuzzer over every format aokit reads, on stable Rust: OBJ, ASCII and binary PLY,
//! GLB, glTF with an external `.bin`, scene files, precomputed occluder files, pose models,
//! reference caches and skinned characters.
//!
//! Each target starts from small valid seeds made here (or shipped in `assets/`), mutates them
//! with a deterministic generator — bit flips, interesting integers and floats over 4-byte
//! words, chunks deleted, repeated and truncated, numbers in text and JSON replaced by extreme
//! ones, aokit's checksums recomputed so that mutants reach the decoders — and runs the whole
//! path a user's file takes: load, world-space scene, BVH, a few rays per vertex, the method
//! that reads the file. It asserts what aokit promises: no panic, no allocation beyond the
//! memory cap (4 GiB live, 1 GiB at once: the process aborts, naming the input), no mutant
//! running longer than 20 s (the watchdog aborts, naming it), and no non-finite or out-of-range
//! result from an input that loaded.
//!
//! `cargo test` runs a fixed number of mutants per target. `AOKIT_FUZZ_SECONDS=N` runs each target
//! for N seconds instead (CI), `AOKIT_FUZZ_SEED` changes the mutation stream. A failing mutant is
//! written to `target/tmp/fuzz-<target>-failure.bin` (and the one running, to
//! `fuzz-<target>-current.bin`), so that it can become a regression test.

use aokit::binfile;
use aokit::mesh::io::{self, Format, LoadOptions};
use aokit::mesh::Mesh;
use aokit::method::{no_progress, Params, Receivers};
use aokit::scene::Scene;
use glam::Vec3;
use serde_json::Value;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------------
// Resource caps.

/// Live bytes above which an allocation fails (the process then aborts).
const MEMORY_CAP: usize = 4 << 30;
/// A single allocation above this fails.
const ALLOCATION_CAP: usize = 1 << 30;
/// Wall time one mutant may take.
const MUTANT_TIME: Duration = Duration::from_secs(20);

struct Capped;
static LIVE: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let size = layout.size();
        if size > ALLOCATION_CAP || LIVE.fetch_add(size, Ordering::Relaxed) + size > MEMORY_CAP {
            if size <= ALLOCATION_CAP {
                LIVE.fetch_sub(size, Ordering::Relaxed);
            }
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        if new_size > old {
            let grow = new_size - old;
            if new_size > ALLOCATION_CAP
                || LIVE.fetch_add(grow, Ordering::Relaxed) + grow > MEMORY_CAP
            {
                if new_size <= ALLOCATION_CAP {
                    LIVE.fetch_sub(grow, Ordering::Relaxed);
                }
                return std::ptr::null_mut();
            }
        } else {
            LIVE.fetch_sub(old - new_size, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Capped = Capped;

fn tmp_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

// ---------------------------------------------------------------------------------------------
// The mutator.

/// xorshift64*: deterministic, seeded per target.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

const WORDS: &[u32] = &[
    0,
    1,
    2,
    3,
    4,
    7,
    8,
    0xff,
    0x100,
    0xffff,
    0x1_0000,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];
const FLOATS: &[f32] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-30,
    1e-20,
    1e-6,
    1e6,
    1e20,
    1e38,
    -1e38,
    f32::MAX,
    f32::MIN_POSITIVE,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NAN,
];
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "3",
    "255",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "1e38",
    "-1e38",
    "3.5e38",
    "1e-30",
    "1e-45",
    "1e300",
    "nan",
    "inf",
    "-inf",
    "0.5",
    "1e6",
    "1e8",
];

/// One byte-level mutation of `b`.
fn mutate_bytes(rng: &mut Rng, b: &mut Vec<u8>) {
    if b.is_empty() {
        b.push(rng.next() as u8);
        return;
    }
    let at = rng.below(b.len());
    match rng.below(9) {
        0 => b[at] ^= 1 << rng.below(8),
        1 => b[at] = *rng.pick(&[0u8, 0xff, 0x7f, 0x80, b'0', b'-', b' ', b'\n']),
        2 | 3 => {
            let w = if rng.below(2) == 0 {
                *rng.pick(WORDS)
            } else {
                rng.pick(FLOATS).to_bits()
            };
            let at = at & !3;
            for (k, byte) in w.to_le_bytes().iter().enumerate() {
                if let Some(x) = b.get_mut(at + k) {
                    *x = *byte;
                }
            }
        }
        4 => {
            let n = rng.below(64).min(b.len() - at);
            b.drain(at..at + n);
        }
        5 => {
            let n = rng.below(64).min(b.len() - at);
            let chunk: Vec<u8> = b[at..at + n].to_vec();
            let to = rng.below(b.len());
            b.splice(to..to, chunk);
        }
        6 => b.truncate(at),
        7 => {
            let n = 1 + rng.below(16);
            for _ in 0..n {
                let k = rng.below(b.len());
                b[k] = rng.next() as u8;
            }
        }
        _ => {
            // A run of one repeated byte: long numbers, long lines.
            let n = rng.below(256);
            let v = b[at];
            b.splice(at..at, std::iter::repeat_n(v, n));
        }
    }
}

/// Replaces one number of a text with an extreme one.
fn mutate_number_in_text(rng: &mut Rng, b: &mut Vec<u8>) {
    let starts: Vec<usize> = (0..b.len())
        .filter(|&i| {
            (b[i].is_ascii_digit() || b[i] == b'-')
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'.'))
        })
        .collect();
    if starts.is_empty() {
        return mutate_bytes(rng, b);
    }
    let s = *rng.pick(&starts);
    let mut e = s + 1;
    while e < b.len() && (b[e].is_ascii_alphanumeric() || b"+-.".contains(&b[e])) {
        e += 1;
    }
    let n = rng.pick(NUMBERS).as_bytes().to_vec();
    b.splice(s..e, n);
}

fn mutate_text(rng: &mut Rng, b: &mut Vec<u8>) {
    for _ in 0..1 + rng.below(3) {
        if rng.below(3) == 0 {
            mutate_bytes(rng, b)
        } else {
            mutate_number_in_text(rng, b)
        }
    }
}

/// Every value of a JSON document, by path, for picking one to change.
fn json_paths(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(path.clone());
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Value::from(i));
                json_paths(x, path, out);
                path.pop();
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                path.push(Value::from(k.clone()));
                json_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn json_at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    // Paths come from the same document, so every step exists.
    path.iter().fold(v, |v, k| match k {
        Value::String(s) => v.get_mut(s.as_str()).expect("an existing key"),
        k => v
            .get_mut(k.as_u64().expect("an index") as usize)
            .expect("an existing index"),
    })
}

/// One structural change of a JSON document: a value replaced by an extreme number, another
/// type, a copy of another value, or removed.
fn mutate_json(rng: &mut Rng, doc: &mut Value) {
    let mut paths = Vec::new();
    json_paths(doc, &mut Vec::new(), &mut paths);
    let path = rng.pick(&paths).clone();
    let other = rng.pick(&paths).clone();
    let donor = other
        .iter()
        .try_fold(&*doc, |v, k| match k {
            Value::String(s) => v.get(s.as_str()),
            k => v.get(k.as_u64()? as usize),
        })
        .cloned()
        .unwrap_or(Value::Null);
    let extreme: Value = match rng.below(4) {
        0 => Value::from(*rng.pick(&[-1i64, 0, 1, 2, 3, 255, 65535, 1 << 31, 1 << 32])),
        1 => serde_json::json!(*rng.pick(&[1e38f64, -1e38, 3e38, 1e-30, 1e-45, 0.5, 1e8, 1e20])),
        2 => Value::from(*rng.pick(&[u64::MAX, 1 << 53, 4_294_967_295])),
        _ => serde_json::json!([0, 0, 0, 0]),
    };
    let target = json_at(doc, &path);
    match rng.below(6) {
        0 | 1 => *target = extreme,
        2 => *target = donor,
        3 => {
            *target = match rng.below(4) {
                0 => Value::Null,
                1 => Value::from("/dev/zero"),
                2 => serde_json::json!([]),
                _ => serde_json::json!({}),
            }
        }
        4 => {
            if let Value::Array(a) = target {
                if !a.is_empty() {
                    let k = rng.below(a.len());
                    a.remove(k);
                }
            } else if let Value::Object(o) = target {
                if let Some(k) = o.keys().nth(rng.below(o.len().max(1))).cloned() {
                    o.remove(&k);
                }
            }
        }
        _ => {
            if let Value::Array(a) = target {
                if let Some(x) = a.first().cloned() {
                    for _ in 0..1 + rng.below(4) {
                        a.push(x.clone());
                    }
                }
            }
        }
    }
}

/// A JSON text (glTF, scene file): mostly structural changes, sometimes bytes and numbers.
fn mutate_json_text(rng: &mut Rng, b: &mut Vec<u8>) {
    match serde_json::from_slice::<Value>(b) {
        Ok(mut json) if rng.below(4) != 0 => {
            for _ in 0..1 + rng.below(3) {
                mutate_json(rng, &mut json);
            }
            *b = serde_json::to_vec(&json).unwrap();
        }
        _ => mutate_text(rng, b),
    }
}

// ---------------------------------------------------------------------------------------------
// GLB framing, so that JSON-level mutants stay well-framed files.

fn glb_split(b: &[u8]) -> Option<(Value, Vec<u8>)> {
    let json_len = u32::from_le_bytes(b.get(12..16)?.try_into().ok()?) as usize;
    let json = serde_json::from_slice(b.get(20..20 + json_len)?).ok()?;
    let rest = b.get(20 + json_len..)?;
    let bin = if rest.len() >= 8 {
        rest[8..].to_vec()
    } else {
        Vec::new()
    };
    Some((json, bin))
}

fn glb_join(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut j = serde_json::to_vec(json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + j.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    out
}

fn mutate_glb(rng: &mut Rng, b: &mut Vec<u8>) {
    match (rng.below(3), glb_split(b)) {
        (0, _) | (_, None) => {
            for _ in 0..1 + rng.below(3) {
                mutate_bytes(rng, b);
            }
        }
        (1, Some((mut json, mut bin))) => {
            // Binary chunk contents: positions, indices, matrices, keys.
            for _ in 0..1 + rng.below(4) {
                mutate_bytes(rng, &mut bin);
            }
            if let Some(buffer) = json
                .get_mut("buffers")
                .and_then(|b| b.get_mut(0))
                .filter(|b| b.is_object())
            {
                buffer["byteLength"] = Value::from(bin.len());
            }
            *b = glb_join(&json, &bin);
        }
        (_, Some((mut json, bin))) => {
            for _ in 0..1 + rng.below(3) {
                mutate_json(rng, &mut json);
            }
            *b = glb_join(&json, &bin);
        }
    }
}

/// aokit's own binary files: mutate the body and recompute the checksum, so the decoders see it.
fn mutate_sealed(rng: &mut Rng, b: &mut Vec<u8>) {
    if rng.below(8) == 0 {
        return mutate_bytes(rng, b);
    }
    let mut body = b[..b.len().saturating_sub(8)].to_vec();
    for _ in 0..1 + rng.below(3) {
        // Keep the magic and version (12 bytes) mostly intact.
        let mut tail = body.split_off(12.min(body.len()));
        mutate_bytes(rng, &mut tail);
        body.extend(tail);
    }
    *b = binfile::seal(body);
}

// ---------------------------------------------------------------------------------------------
// Checks on what loaded.

/// What a loaded scene must satisfy, then a few rays per vertex through the reference.
fn check_scene(scene: &Scene) {
    let mesh = scene.world_mesh();
    check_mesh(&mesh);
    if mesh.vertex_count() > 200_000 {
        return;
    }
    let m = aokit::registry::create("reference", &Params::new().with("samples", 4)).unwrap();
    let mut m = m
        .prepare(scene)
        .unwrap_or_else(|e| panic!("reference prepares on any scene that loads: {e}"));
    let out = m.evaluate(&Receivers::Vertices, &no_progress).unwrap();
    check_visibility(&out.visibility, mesh.vertex_count());
}

fn check_mesh(mesh: &Mesh) {
    assert!(!mesh.triangles.is_empty(), "a loaded mesh has no triangles");
    let n = mesh.vertex_count();
    assert_eq!(mesh.normals.len(), n);
    for p in &mesh.positions {
        assert!(
            p.is_finite() && p.abs().max_element() <= aokit::mesh::MAX_COORDINATE,
            "a loaded position is out of range: {p}"
        );
    }
    assert!(mesh.normals.iter().all(|v| v.is_finite()));
    assert!(mesh
        .triangles
        .iter()
        .all(|t| t.iter().all(|&i| (i as usize) < n)));
}

fn check_visibility(v: &[f32], n: usize) {
    assert_eq!(v.len(), n);
    if let Some(x) = v.iter().find(|x| !(0.0..=1.0).contains(*x)) {
        panic!("visibility {x} out of [0, 1]");
    }
}

// ---------------------------------------------------------------------------------------------
// The driver.

type Mutator = fn(&mut Rng, &mut Vec<u8>);

/// Runs `run` on mutants of `seeds` for the configured budget; panics (failing the test) with
/// the first failing mutant saved.
fn campaign(target: &str, seeds: &[Vec<u8>], mutate: Mutator, run: &(dyn Fn(&[u8]) + Sync)) {
    let budget = std::env::var("AOKIT_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok());
    let count: usize = if budget.is_some() { usize::MAX } else { 150 };
    let seed = std::env::var("AOKIT_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(1);
    let dir = tmp_dir();
    let current = dir.join(format!("fuzz-{target}-current.bin"));
    let failure = dir.join(format!("fuzz-{target}-failure.bin"));
    let mut rng = Rng::new(seed ^ aokit::binfile::fnv1a(target.as_bytes()));
    let start = Instant::now();

    quiet_third_party_panics();
    // The seeds themselves must load and pass (a fuzzer over broken seeds tests nothing).
    for s in seeds {
        run(s);
    }
    // Watchdog: a mutant running past MUTANT_TIME aborts the process, naming the saved input.
    let started = std::sync::Arc::new(std::sync::Mutex::new(Instant::now()));
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    // Stops the watchdog however the campaign ends, a failing mutant's panic included.
    struct Done(std::sync::Arc<std::sync::atomic::AtomicBool>);
    impl Drop for Done {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
        }
    }
    let _done = Done(done.clone());
    let watchdog = {
        let (started, done, current) = (started.clone(), done.clone(), current.clone());
        let target = target.to_string();
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let t = *started.lock().unwrap_or_else(|e| e.into_inner());
                if t.elapsed() > MUTANT_TIME && !done.load(Ordering::Relaxed) {
                    eprintln!(
                        "fuzz {target}: a mutant ran past {MUTANT_TIME:?}: {}",
                        current.display()
                    );
                    std::process::abort();
                }
            }
        })
    };
    let mut ran = 0usize;
    while ran < count && budget.is_none_or(|b| start.elapsed().as_secs_f64() < b) {
        let mut b = rng.pick(seeds).clone();
        for _ in 0..1 + rng.below(2) {
            mutate(&mut rng, &mut b);
        }
        std::fs::write(&current, &b).unwrap();
        *started.lock().unwrap_or_else(|e| e.into_inner()) = Instant::now();
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(&b)));
        if let Err(e) = result {
            std::fs::write(&failure, &b).unwrap();
            done.store(true, Ordering::Relaxed);
            let what = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!(
                "fuzz {target}: mutant {ran} failed ({what}); saved to {}",
                failure.display()
            );
        }
        ran += 1;
    }
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    eprintln!(
        "fuzz {target}: {ran} mutants in {:.1} s, no failure",
        start.elapsed().as_secs_f64()
    );
}

/// Panics inside third-party parsers that aokit's readers catch (and turn into a format error)
/// would print their message for every such mutant: those are silenced, aokit's own are not.
fn quiet_third_party_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let third_party = info
                .location()
                .is_some_and(|l| l.file().contains(".cargo/registry"));
            if !third_party {
                default(info);
            }
        }));
    });
}

/// Loads bytes of a mesh format (with `dir` for external files) and checks the scene.
fn run_mesh(bytes: &[u8], format: Format, dir: &Path) {
    // The header count `--max-memory` judges a file by before loading it.
    let _ = io::declared_triangles_in(bytes, format);
    let loaded = io::load_bytes_with(bytes, format, Some(dir), &LoadOptions::default());
    if let Ok(scene) = loaded {
        check_scene(&scene);
    } else if let Err(e) = loaded {
        assert!(!e.message.is_empty() && !e.message.contains('\n'));
    }
}

// ---------------------------------------------------------------------------------------------
// Seeds.

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

const CUBE_OBJ: &str = "# a unit cube with UVs and normals, one quad face, negative indices
v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1
vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1
vn 0 0 -1\nvn 0 0 1
f 1/1/1 3/3/1 2/2/1\nf 1/1/1 4/4/1 3/3/1
f 5/1/2 6/2/2 7/3/2 8/4/2
f 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf -8 -4 -1\nf -8 -1 -5
";

const CUBE_PLY: &str = "ply
format ascii 1.0
comment a unit cube, quads
element vertex 8
property float x
property float y
property float z
property float nx
property float ny
property float nz
element face 6
property list uchar int vertex_indices
end_header
0 0 0 0 0 -1
1 0 0 0 0 -1
1 1 0 0 0 -1
0 1 0 0 0 -1
0 0 1 0 0 1
1 0 1 0 0 1
1 1 1 0 0 1
0 1 1 0 0 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 1 2 6 5
4 2 3 7 6
4 3 0 4 7
";

fn cube() -> Mesh {
    io::load_bytes(CUBE_OBJ.as_bytes(), Format::Obj, None)
        .unwrap()
        .world_mesh()
}

fn binary_ply_seed() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cube.ply");
    let m = cube();
    io::write_ply(&path, &m, &vec![0.5; m.vertex_count()]).unwrap();
    std::fs::read(path).unwrap()
}

fn glb_seeds() -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cube.glb");
    let m = cube();
    io::write_gltf(&path, &m, &vec![0.5; m.vertex_count()]).unwrap();
    let plain = std::fs::read(&path).unwrap();
    // The same file with a node hierarchy: a parent with a TRS and a child with a matrix.
    let (mut json, bin) = glb_split(&plain).unwrap();
    json["nodes"] = serde_json::json!([
        { "children": [1], "translation": [1.0, 2.0, 3.0], "rotation": [0.0, 0.6, 0.0, 0.8], "scale": [2.0, 2.0, 2.0] },
        { "mesh": 0, "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0.5,0,0,1] }
    ]);
    json["scenes"] = serde_json::json!([{ "nodes": [0] }]);
    json["scene"] = Value::from(0);
    vec![plain, glb_join(&json, &bin)]
}

/// `.gltf` JSON whose buffer lives in `cube.bin` beside it.
fn gltf_with_bin(dir: &Path) -> Vec<u8> {
    let (mut json, bin) = glb_split(&glb_seeds()[1]).unwrap();
    json["buffers"][0]["uri"] = Value::from("cube.bin");
    std::fs::write(dir.join("cube.bin"), bin).unwrap();
    serde_json::to_vec_pretty(&json).unwrap()
}

fn scene_seed(dir: &Path) -> Vec<u8> {
    std::fs::write(dir.join("cube.obj"), CUBE_OBJ).unwrap();
    serde_json::to_vec_pretty(&serde_json::json!({
        "aokit_scene": 1,
        "duration": 2.0,
        "objects": [
            { "name": "ground", "shape": "plane", "size": 4.0, "occluder": false },
            { "name": "cube", "mesh": "cube.obj", "scale": 0.5, "translation": [0.0, 0.0, 0.0] },
            { "name": "crate", "shape": "box", "size": 0.4,
              "keys": [
                { "time": 0.0, "translation": [-0.5, 0.0, 1.0] },
                { "time": 2.0, "translation": [-0.4, 0.0, 0.6], "rotation_deg": [0, 25, 0] }
              ] },
            { "name": "ball", "shape": "sphere", "radius": 0.3, "translation": [0.3, 1.0, -0.9] }
        ]
    }))
    .unwrap()
}

// ---------------------------------------------------------------------------------------------
// Targets.

#[test]
fn fuzz_obj() {
    let dir = tempfile::tempdir().unwrap();
    let bunny_head: Vec<u8> = std::fs::read(assets().join("stanford-bunny.obj"))
        .unwrap()
        .into_iter()
        .take(4000)
        .collect();
    let bunny_head = {
        // Whole lines only, and faces that reference the vertices kept.
        let text = String::from_utf8(bunny_head).unwrap();
        let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("v ")).collect();
        let mut s = lines.join("\n");
        s.push_str("\nf 1 2 3\nf 2 3 4\nf 1 3 5\n");
        s.into_bytes()
    };
    campaign(
        "obj",
        &[CUBE_OBJ.as_bytes().to_vec(), bunny_head],
        mutate_text,
        &|b| run_mesh(b, Format::Obj, dir.path()),
    );
}

#[test]
fn fuzz_ply() {
    let dir = tempfile::tempdir().unwrap();
    let ascii = CUBE_PLY.as_bytes().to_vec();
    let binary = binary_ply_seed();
    campaign(
        "ply",
        &[ascii, binary],
        |rng, b| {
            if b.starts_with(b"ply\nformat ascii") && rng.below(2) == 0 {
                mutate_text(rng, b)
            } else {
                mutate_bytes(rng, b)
            }
        },
        &|b| run_mesh(b, Format::Ply, dir.path()),
    );
}

#[test]
fn fuzz_glb() {
    let dir = tempfile::tempdir().unwrap();
    campaign("glb", &glb_seeds(), mutate_glb, &|b| {
        run_mesh(b, Format::Glb, dir.path())
    });
}

#[test]
fn fuzz_gltf_with_external_buffer() {
    let dir = tempfile::tempdir().unwrap();
    let seed = gltf_with_bin(dir.path());
    campaign("gltf", &[seed], mutate_json_text, &|b| {
        run_mesh(b, Format::Gltf, dir.path())
    });
}

#[test]
fn fuzz_scene_file() {
    let dir = tempfile::tempdir().unwrap();
    let seed = scene_seed(dir.path());
    let run = |b: &[u8]| {
        // Posed at its start, middle and end, as --frames would.
        for t in [0.0, 1.0, 2.0] {
            let options = LoadOptions {
                time: t,
                ..Default::default()
            };
            match io::load_bytes_with(b, Format::Scene, Some(dir.path()), &options) {
                Ok(scene) => check_scene(&scene),
                Err(e) => assert!(!e.message.contains('\n')),
            }
        }
    };
    campaign("scene", &[seed], mutate_json_text, &run);
}

/// Occluder files (`aokit precompute`) of both kinds, read by the methods that use them.
#[test]
fn fuzz_occluder_files() {
    let dir = tempfile::tempdir().unwrap();
    let crate_mesh = aokit::mesh::shapes::box_mesh(Vec3::splat(-0.5), Vec3::splat(0.5), false);
    // Small settings, so that a mutant the methods refuse (and recompute) stays cheap.
    let settings = |method: &str| match method {
        "fields" => Params::new().with("resolution", 8).with("rays", 64),
        _ => Params::new().with("resolution", 8).with("rays", 64),
    };
    let mut seeds = Vec::new();
    for method in ["fields", "grid"] {
        let m = aokit::registry::create(method, &settings(method)).unwrap();
        let file = m.occluder_file(&crate_mesh).unwrap().unwrap();
        seeds.push(file.to_bytes());
    }
    let path = dir.path().join("crate.aokit");
    let run = |b: &[u8]| {
        std::fs::write(&path, b).unwrap();
        if aokit::occluder::OccluderFile::from_bytes(b).is_err() {
            return;
        }
        let mut scene = Scene::from_meshes(vec![crate_mesh.clone(), ground()]);
        scene.instances_mut()[0].precomputed = vec![path.clone()];
        scene.instances_mut()[1].transform =
            glam::Affine3A::from_translation(Vec3::new(0.0, -0.5, 0.0));
        for method in ["fields", "grid"] {
            let m = aokit::registry::create(method, &settings(method)).unwrap();
            if let Ok(mut m) = m.prepare(&scene) {
                let out = m.evaluate(&Receivers::Vertices, &no_progress).unwrap();
                check_visibility(&out.visibility, scene.vertex_count());
            }
        }
    };
    campaign("occluder", &seeds, mutate_sealed, &run);
}

fn ground() -> Mesh {
    let positions = vec![
        Vec3::new(-2.0, 0.0, -2.0),
        Vec3::new(2.0, 0.0, -2.0),
        Vec3::new(2.0, 0.0, 2.0),
        Vec3::new(-2.0, 0.0, 2.0),
    ];
    Mesh::from_parts(positions, vec![[0, 2, 1], [0, 3, 2]], None, None)
        .unwrap()
        .0
}

fn character() -> aokit::animated::skin::Character {
    aokit::animated::skin::Character::load(&assets().join("animated/CesiumMan.glb")).unwrap()
}

/// Skinned characters (`aokit train`, `bake --clip`): loaded and posed at a few times of every
/// clip; posed positions must be finite.
#[test]
fn fuzz_character() {
    let dir = tempfile::tempdir().unwrap();
    let seeds = vec![
        std::fs::read(assets().join("animated/CesiumMan.glb")).unwrap(),
        std::fs::read(assets().join("animated/Fox.glb")).unwrap(),
    ];
    let run = |b: &[u8]| {
        let Ok(c) = aokit::animated::skin::Character::from_bytes(b, Some(dir.path())) else {
            return;
        };
        for clip in 0..c.clips.len().min(3) {
            for t in [0.0, 0.37, 1e6] {
                let locals = c.locals_at(clip, t);
                let posed = c.pose(&locals);
                check_mesh(&posed);
            }
        }
    };
    campaign("character", &seeds, mutate_glb, &run);
}

/// Pose models and reference caches of `aokit train`, applied to the character they name.
#[test]
fn fuzz_model_and_cache_files() {
    use aokit::animated::{self as an, PoseRef};
    let dir = tempfile::tempdir().unwrap();
    let c = character();
    let clip = c.clips[0].name.clone();
    let poses: Vec<PoseRef> = [0.0f32, 0.5, 1.0]
        .iter()
        .map(|&time| PoseRef {
            clip: clip.clone(),
            time,
        })
        .collect();
    let encoding = an::model_entry("linear").unwrap().default_features;
    let cache = dir.path().join("seed.cache");
    let set = an::cached_pose_set(&c, &poses, encoding, 1, 0, Some(&cache)).unwrap();
    let mut seeds = vec![std::fs::read(&cache).unwrap()];
    for model in ["linear", "clustered"] {
        let entry = an::model_entry(model).unwrap();
        let set = an::with_features(&c, &set, entry.default_features).unwrap();
        let params = Params::new().with("clusters", 2);
        let m = match (entry.train)(&set, &params) {
            Ok(m) => m,
            Err(_) => (entry.train)(&set, &Params::new()).unwrap(),
        };
        let file = an::ModelFile {
            model: m,
            encoding: entry.default_features,
            character: aokit::occluder::fingerprint(&c.rest),
            vertices: c.rest.vertex_count(),
            poses: set.poses.clone(),
        };
        seeds.push(file.to_bytes());
    }
    let path = dir.path().join("mutant.bin");
    let run = |b: &[u8]| {
        std::fs::write(&path, b).unwrap();
        if b.get(..8) == seeds[0].get(..8) {
            // A cache: every pose it holds is asked for, so nothing is traced anew unless the
            // mutant changed a pose (then one pose at one ray per vertex).
            let scratch = dir.path().join("scratch.cache");
            std::fs::copy(&path, &scratch).unwrap();
            if let Ok(s) = an::cached_pose_set(&c, &poses, encoding, 1, 0, Some(&scratch)) {
                for v in &s.visibility {
                    check_visibility(v, c.rest.vertex_count());
                }
            }
            return;
        }
        let Ok(file) = an::ModelFile::read(&path, Some(&c)) else {
            return;
        };
        let locals = c.locals_at(0, 0.25);
        let x = an::pose_features(&c, &locals, file.encoding);
        let mut out = vec![0.0; c.rest.vertex_count()];
        file.model.evaluate_into(&x, &mut out);
        assert!(
            out.iter().all(|v| v.is_finite()),
            "a model evaluated to NaN"
        );
    };
    campaign("model", &seeds, mutate_sealed, &run);
}
