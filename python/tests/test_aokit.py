"""The Python package against the `aokit` command: identical values for identical inputs and
options, closed forms, errors as the command words them, the GIL released, and batches."""

import json
import threading

import numpy as np
import pytest
from PIL import Image

import aokit
from conftest import ASSETS, read_ply, run_cli


def png16(path):
    return np.array(Image.open(path), dtype=np.uint16)


def quantized16(values):
    return (np.clip(values, 0.0, 1.0) * 65535.0 + 0.5).astype(np.uint16)


def test_bake_equals_the_command_bit_for_bit(tmp_path, bunny):
    out = tmp_path / "bunny.ply"
    run_cli("bake", bunny, "-o", out, "--samples", 32, "--seed", 5, "--quiet")
    cli = read_ply(out)
    m = aokit.load(bunny)
    assert m.vertices.shape == (35947, 3) and m.faces.dtype == np.uint32
    v = aokit.bake(m.vertices, m.faces, normals=m.normals, samples=32, seed=5)
    assert v.dtype == np.float32 and v.shape == (35947,)
    assert np.array_equal(v, cli["visibility"])
    # The OBJ has no normals: the ones aokit computes from the faces are the file's.
    assert np.array_equal(aokit.bake(m.vertices, m.faces, samples=32, seed=5), v)
    # float64 vertices and int64 faces (numpy's defaults) and a non-contiguous view read alike.
    wide = np.asfortranarray(m.vertices.astype(np.float64))
    assert np.array_equal(aokit.bake(wide, m.faces.astype(np.int64), samples=32, seed=5), v)
    # Occlusion with invert, as `--invert` writes it.
    out = tmp_path / "occ.ply"
    run_cli("bake", bunny, "-o", out, "--samples", 32, "--seed", 5, "--invert", "--quiet")
    occ = aokit.bake(m.vertices, m.faces, samples=32, seed=5, invert=True)
    assert np.array_equal(occ, read_ply(out)["occlusion"])


def test_threads_do_not_change_values_and_seeds_do(bunny):
    m = aokit.load(bunny)
    one = aokit.bake(m.vertices, m.faces, samples=16, seed=1, threads=1)
    two = aokit.bake(m.vertices, m.faces, samples=16, seed=1, threads=2)
    assert np.array_equal(one, two)
    assert not np.array_equal(one, aokit.bake(m.vertices, m.faces, samples=16, seed=2))


def test_other_methods_and_their_parameters_equal_the_command(tmp_path, bunny):
    out = tmp_path / "discs.ply"
    run_cli("bake", bunny, "-o", out, "--method", "discs", "--params", "passes=3", "--quiet")
    m = aokit.load(bunny)
    v = aokit.bake(m.vertices, m.faces, method="discs", passes=3)
    assert np.array_equal(v, read_ply(out)["visibility"])


def test_a_trimesh_is_baked_as_its_arrays(tmp_path, bunny):
    trimesh = pytest.importorskip("trimesh")
    # A PLY that aokit wrote: trimesh keeps its vertex order with process=False.
    ply = tmp_path / "in.ply"
    run_cli("bake", bunny, "-o", ply, "--samples", 1, "--quiet")
    out = tmp_path / "out.ply"
    run_cli("bake", ply, "-o", out, "--samples", 16, "--seed", 3, "--quiet")
    tm = trimesh.load(ply, process=False)
    v = aokit.bake(tm, samples=16, seed=3, normals=np.asarray(read_ply(ply)[["nx", "ny", "nz"]].tolist()))
    assert np.array_equal(v, read_ply(out)["visibility"])


def test_values_line_up_with_the_file_through_load_and_by_position(spot):
    trimesh = pytest.importorskip("trimesh")
    m = aokit.load(spot)
    v = aokit.bake(m.vertices, m.faces, samples=16, seed=1)
    tm = trimesh.load(spot, process=False)
    # trimesh splits spot's vertices at its UV seams even with process=False: its order is
    # not the file's, and a bake of it does not line up with the file.
    assert len(tm.vertices) > len(m.vertices)
    on_trimesh = aokit.by_position(v, m.vertices, tm.vertices)
    assert on_trimesh.shape == (len(tm.vertices),)
    # Every trimesh vertex took the value of the file's vertex at its position.
    file_index = {tuple(p): i for i, p in enumerate(m.vertices.tolist())}
    k = [file_index[tuple(p)] for p in np.asarray(tm.vertices, np.float32).tolist()]
    assert np.array_equal(on_trimesh, v[k])
    with pytest.raises(ValueError, match="at no position"):
        aokit.by_position(v, m.vertices, np.array([[9.0, 9.0, 9.0]]))


def test_points_meet_closed_forms():
    # A 200 × 200 ground and a unit cube standing on it, its base from (0,0,0) to (1,0,1).
    ground = np.array([[-100, 0, -100], [100, 0, -100], [100, 0, 100], [-100, 0, 100]], float)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    faces = [[0, 2, 1], [0, 3, 2]]
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    for q in quads:
        q = [i + 4 for i in q]
        faces += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    v = np.vstack([ground, cube])
    f = np.array(faces)
    up = np.array([[0.0, 1.0, 0.0]] * 3)
    pts = np.array([[50.0, 0.0, 50.0], [0.5, 1.0, 0.5], [0.5, 0.5, 0.5]])
    vis = aokit.bake_points(v, f, pts, up, samples=4096, seed=1)
    # Open sky above the far ground and the cube's top; inside the cube, nothing gets out.
    assert vis[0] == pytest.approx(1.0, abs=1e-6)
    assert vis[1] == pytest.approx(1.0, abs=1e-6)
    assert vis[2] == pytest.approx(0.0, abs=1e-6)
    # Next to a wall of the cube (height 1) at distance d, the open sky seen from a point on the
    # ground facing up is 1 − (view factor of the wall, a 1 × 1 rectangle): checked against
    # the reference's own standard error at 4096 rays.
    d = 0.5
    p = np.array([[0.5, 0.0, 1.0 + d]])
    # View factor from a differential area to a perpendicular rectangle (one edge on the area's
    # plane at distance d, width 1 centred, height 1), by the standard two-rectangle formula
    # for each half of width 0.5.
    def half(a, b, c):  # a: half-width, b: height, c: distance
        x, y = a / c, b / c
        return (np.arctan(x) - 1 / np.sqrt(1 + y * y) * np.arctan(x / np.sqrt(1 + y * y))) / (2 * np.pi)

    blocked = 2 * half(0.5, 1.0, d)
    got = aokit.bake_points(v, f, p, up[:1], samples=4096, seed=2)[0]
    se = np.sqrt(blocked * (1 - blocked) / 4096)
    assert abs(got - (1 - blocked)) < 4 * se + 1e-3, (got, 1 - blocked)


def test_texture_equals_the_command(tmp_path, spot):
    out = tmp_path / "spot.png"
    run_cli("bake", spot, "--texture", 64, "--samples", 16, "--seed", 2, "-o", out, "--quiet")
    m = aokit.load(spot)
    tex = aokit.bake_texture(m.vertices, m.faces, m.uvs, 64, samples=16, seed=2)
    assert tex.shape == (64, 64) and tex.dtype == np.float32
    assert np.array_equal(quantized16(tex), png16(out))
    # Per-vertex UVs in OBJ's convention, through trimesh: the same texture up to the noise of
    # 16 rays (trimesh splits the seams' vertices, so the points' normals and rays differ
    # there). The v axis read unflipped would put the AO elsewhere: no likeness left.
    trimesh = pytest.importorskip("trimesh")
    tm = trimesh.load(spot, process=False)
    again = aokit.bake_texture(tm, None, None, 64, samples=16, seed=2)
    likeness = lambda a: np.corrcoef(a.ravel(), tex.ravel())[0, 1]  # noqa: E731
    assert likeness(again) > 0.95 and np.abs(again - tex).mean() < 0.03
    unflipped = aokit.bake_texture(tm.vertices, tm.faces, tm.visual.uv, 64, samples=16, seed=2)
    assert likeness(unflipped) < 0.6


def test_render_equals_the_command(tmp_path, bunny):
    out = tmp_path / "bunny.png"
    run_cli("render", bunny, "-o", out, "--width", 64, "--height", 48, "--samples", 8, "--quiet")
    m = aokit.load(bunny)
    img = aokit.render(m.vertices, m.faces, width=64, height=48, samples=8)
    assert img.shape == (48, 64)
    assert np.array_equal(quantized16(img), png16(out))


def test_compare_returns_the_commands_json(tmp_path, bunny):
    out = tmp_path / "cmp.json"
    run_cli("compare", bunny, "--methods", "discs,lightsphere", "--reference-samples", 64, "--json", out, "--quiet")
    cli = json.loads(out.read_text())
    py = aokit.compare(bunny, methods="discs,lightsphere", reference_samples=64)

    def strip(v):
        # Times differ between runs; every other figure is the same.
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if not k.endswith(("_s", "seconds")) and "per_s" not in k}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    assert strip(py) == strip(cli)
    assert [r["method"] for r in py["rows"]] == ["discs", "lightsphere"]


def test_methods_lists_the_registry():
    ms = {m["name"]: m for m in aokit.methods()}
    assert {"reference", "discs", "fields", "grid", "hemiraster", "lightsphere", "gtao", "linear", "clustered"} <= set(ms)
    samples = next(p for p in ms["reference"]["params"] if p["name"] == "samples")
    assert samples["default"] == "256"
    assert samples["unit"] == "rays" and samples["valid"] == "in 1..=16777216"
    threshold = next(p for p in ms["discs"]["params"] if p["name"] == "threshold")
    assert threshold["applies"] == "brute=false"
    assert ms["gtao"]["receivers"] == ["pixels"]


def test_errors_carry_the_commands_messages(tmp_path):
    tri = np.array([[0, 1, 2]])
    with pytest.raises(aokit.AokitError, match="vertex 1 has a non-finite coordinate"):
        aokit.bake(np.array([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], float), tri)
    with pytest.raises(aokit.AokitError, match="face 0 references vertex 5 but there are only 3 vertices"):
        aokit.bake(np.eye(3), np.array([[0, 1, 5]]))
    with pytest.raises(aokit.AokitError, match="face 0 has index -1"):
        aokit.bake(np.eye(3), np.array([[0, 1, -1]]))
    with pytest.raises(aokit.AokitError, match="expected shape"):
        aokit.bake(np.zeros((3, 2)), tri)
    with pytest.raises(TypeError):
        aokit.bake(np.array([["a", "b", "c"]]), tri)
    r = run_cli("bake", ASSETS / "spot.obj", "-o", tmp_path / "x.ply", "--method", "nope", check=False)
    assert r.returncode == 2
    message = r.stderr.strip().removeprefix("aokit: error: ")
    with pytest.raises(aokit.AokitError) as e:
        aokit.bake(np.eye(3), tri, method="nope")
    assert str(e.value) == message
    with pytest.raises(aokit.AokitError, match="method 'discs' has no 'samples' parameter"):
        aokit.bake(np.eye(3), tri, method="discs", samples=8)
    with pytest.raises(aokit.AokitError, match="no such file"):
        aokit.load(tmp_path / "missing.obj")
    with pytest.raises(aokit.AokitError, match="threads must be at least 1"):
        aokit.bake(np.eye(3), tri, threads=0)


def test_the_gil_is_released_while_aokit_works(bunny):
    m = aokit.load(bunny)
    done = threading.Event()
    spins = 0

    def work():
        aokit.bake(m.vertices, m.faces, samples=64, threads=1)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        spins += 1
    t.join()
    # Held, the GIL would let this loop run only in the interpreter's switch intervals around
    # the call (a handful of times); released, it runs throughout the bake (about a second).
    assert spins > 100_000, spins


def test_batch_writes_what_the_command_writes(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    for name in ("spot.obj", "teapot.obj"):
        (lib / name).write_bytes((ASSETS / name).read_bytes())
    (lib / "broken.ply").write_text("not a ply")
    cli_out, py_out = tmp_path / "cli", tmp_path / "py"
    r = run_cli("batch", lib, "-o", cli_out, "--set", "samples=8", "--quiet", check=False)
    assert r.returncode == 2  # broken.ply
    summary = aokit.batch(lib, py_out, samples=8)
    assert summary["failed"] == 1 and summary["baked"] == 2
    assert (py_out / "summary.json").read_bytes() == (cli_out / "summary.json").read_bytes()
    for name in ("spot.ao.ply", "teapot.ao.ply"):
        assert (py_out / name).read_bytes() == (cli_out / name).read_bytes()
    again = aokit.batch(lib, py_out, samples=8)
    assert again["current"] == 2
