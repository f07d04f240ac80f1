"""Writes every trial scene into scenes/. Each many-triangle ground X has an equivalent
simple ground X-eq (<= 16 triangles, kept as is) where possible, and X-pinch = X plus a tiny
pinched pair of triangles far from the objects, which makes outline_triangulation refuse, so
the original triangles are used (same shape, different code path)."""
import random
from lib import *
rng = random.Random(1)
N = 40; h = 2 * H / N

def both(name, b, eq=None, pinch=True, **kw):
    save(name, b.mesh(), **kw)
    if pinch:
        add_pinch(b); save(name + "-pinch", b.mesh(), **kw)
    if eq is not None:
        save(name + "-eq", eq.mesh() if isinstance(eq, Builder) else eq, **kw)

def poly_simple(outer_quads):
    b = Builder()
    for q in outer_quads: b.quad(*q)
    return b

# 1. T-junctions: checkerboard of split cells; and random splits
both("tjunc-checker", grid(N, split=lambda i, j: (i + j) % 2 == 0), grid(1))
both("tjunc-random", grid(N, split=lambda i, j: rng.random() < 0.3), grid(1))
# T-junctions only on a line: one row split
both("tjunc-row", grid(N, split=lambda i, j: j == 13), grid(1))

# 2. hole under the ball (ball centre (1.0, -0.75), r 0.25): cells i 24..27, j 14..17 -> x [0.6,1.2], z [-0.9,-0.3]
hole = lambda i, j: 24 <= i < 28 and 14 <= j < 18
def holed_simple(x0, x1, z0, z1):
    return poly_simple([(-H, -H, H, z0), (-H, z1, H, H), (-H, z0, x0, z1), (x1, z0, H, z1)])
both("hole", grid(N, keep=lambda i, j: not hole(i, j)), holed_simple(0.6, 1.2, -0.9, -0.3))
# a hole reaching the outer boundary along an edge (a notch from x=+3 to under the ball)
notch = lambda i, j: i >= 24 and 14 <= j < 18
both("notch", grid(N, keep=lambda i, j: not notch(i, j)),
     poly_simple([(-H, -H, H, -0.9), (-H, -0.3, H, H), (-H, -0.9, 0.6, -0.3)]))
# a hole touching the outer boundary at one vertex: hole cells i 1..3, j 14..17 plus notch cell i 0, j 18
touch = lambda i, j: (1 <= i < 4 and 14 <= j < 18) or (i == 0 and j == 18)
both("hole-touch", grid(N, keep=lambda i, j: not (touch(i, j) or hole(i, j))), None)
# 3. pinch: two grounds in one mesh touching at the corner (0,0)
pin = lambda i, j: (i < N // 2) == (j < N // 2)
both("two-corner", grid(N, keep=pin), poly_simple([(-H, -H, 0, 0), (0, 0, H, H)]), pinch=False)
# two grounds apart (not touching): gap of one cell
apart = lambda i, j: (i < 19 and j < 19) or (i >= 20 and j >= 20)
both("two-apart", grid(N, keep=apart), poly_simple([(-H, -H, -H + 19 * h, -H + 19 * h), (-H + 20 * h, -H + 20 * h, H, H)]))

# 4. annulus: octagon ring, inner radius 0.5 (circumradius), outer 2.9, each of 8 quads cut k x k
def octa_ring(k, ri=0.5, ro=2.9, sides=8, dup_seams=False):
    b = Builder(); M = sides
    ang = [2 * math.pi * m / M + 0.1 for m in range(M)]
    O = [(ro * math.cos(a), ro * math.sin(a)) for a in ang]; I = [(ri * math.cos(a), ri * math.sin(a)) for a in ang]
    vid = {}
    def P(a, r, seg):
        a %= M * k
        key = (a, r) if not dup_seams else (a, r, seg)
        if key not in vid:
            m, f = divmod(a, k); f /= k
            ox = O[m][0] + (O[(m + 1) % M][0] - O[m][0]) * f; oz = O[m][1] + (O[(m + 1) % M][1] - O[m][1]) * f
            ix = I[m][0] + (I[(m + 1) % M][0] - I[m][0]) * f; iz = I[m][1] + (I[(m + 1) % M][1] - I[m][1]) * f
            t = r / k
            vid[key] = b.vnew(np.float32(ix + (ox - ix) * t), np.float32(iz + (oz - iz) * t))
        return vid[key]
    for a in range(M * k):
        seg = a // k
        for r in range(k):
            p, q, s, t = P(a, r, seg), P(a + 1, r, seg), P(a + 1, r + 1, seg), P(a, r + 1, seg)
            b.tri(p, q, s); b.tri(p, s, t)
    return b
both("annulus", octa_ring(12), octa_ring(1))
# round annulus: 512 sides, 1 radial cut -> 1024 triangles (no <=16 equivalent; pinch = original)
both("annulus-round", octa_ring(1, ri=0.5, ro=2.9, sides=512), None)

# 5. overlapping duplicates: every triangle twice, reversed (double-sided export)
def dup(b, reverse=True, frac=1.0):
    extra = [((a, c, bb) if reverse else (a, bb, c)) for (a, bb, c) in b.tris if rng.random() < frac]
    b.tris += extra; return b
both("dup-all", dup(grid(N)), dup(grid(1)), pinch=False)
both("dup-some", dup(grid(N), frac=0.1), None, pinch=False)
# a decal: a separate patch (own vertices) lying on the ground under the ball, overlapping it
def decal(b, x0=0.5, x1=1.5, z0=-1.25, z1=-0.25, n=4):
    hh = (x1 - x0) / n
    for i in range(n):
        for j in range(n):
            b.quad(x0 + i * hh, z0 + j * hh, x0 + (i + 1) * hh, z0 + (j + 1) * hh, v=lambda x, z: b.vnew(x, z))
    return b
both("decal", decal(grid(N)), decal(grid(1), n=1), pinch=False)

# 6. mixed windings
def flip_some(b, frac=0.5):
    b.tris = [((a, c, bb) if rng.random() < frac else (a, bb, c)) for (a, bb, c) in b.tris]; return b
both("mixed-winding", flip_some(grid(N)), grid(1))

# 7. degenerate triangles mixed in: repeated-index and collinear (a, midpoint-less) ones
def degen(b, count=200):
    n = len(b.tris)
    for _ in range(count):
        a, bb, c = b.tris[rng.randrange(n)]
        b.tris.append((a, a, bb))
    return b
both("degen-repeat", degen(grid(N)), grid(1))
def degen_collinear(b, count=200):
    # a zero-area triangle along a row of three grid vertices (x, x+h, x+2h) at z
    for _ in range(count):
        i, j = rng.randrange(N - 1), rng.randrange(N + 1)
        x, z = -H + i * h, -H + j * h
        b.tri(b.v(x, z), b.v(x + h, z), b.v(x + 2 * h, z))
    return b
both("degen-collinear", degen_collinear(grid(N)), grid(1))

# 8a. comb: a base strip z in [-3,-2.4] of 2500 cells and 1250 teeth up to z=3 -> ~5000 outline vertices
def comb(teeth=1250):
    b = Builder(); w = 2 * H / (2 * teeth)
    for i in range(2 * teeth):
        b.quad(-H + i * w, -H, -H + (i + 1) * w, -2.4)
        if i % 2 == 0:
            b.quad(-H + i * w, -2.4, -H + (i + 1) * w, H)
    return b
both("comb", comb(), None)
# 8b. spiral strip: archimedean, 10 turns, 2500 segments -> 5000 outline vertices
def spiral(seg=2500, turns=10, r0=0.1, r1=2.9):
    b = Builder(); ins, outs = [], []
    pitch = (r1 - r0) / turns; w = pitch * 0.5
    for k in range(seg + 1):
        th = 2 * math.pi * turns * k / seg; r = r0 + pitch * th / (2 * math.pi)
        c, s = math.cos(th), math.sin(th)
        ins.append(b.vnew(np.float32((r - w / 2) * c), np.float32((r - w / 2) * s)))
        outs.append(b.vnew(np.float32((r + w / 2) * c), np.float32((r + w / 2) * s)))
    for k in range(seg):
        b.tri(ins[k], outs[k], outs[k + 1]); b.tri(ins[k], outs[k + 1], ins[k + 1])
    return b
both("spiral", spiral(), None)

# 9. seams: cells left of x=0 use their own vertex copies (exact same positions)
def seam(mode):
    b = Builder(); left = {}
    def vleft(x, z):
        if abs(x) < 1e-12:
            xx = {"exact": 0.0, "negzero": -0.0, "ulp": float(np.nextafter(np.float32(0), np.float32(-1)))}[mode]
            key = (x, z)
            if key not in left: left[key] = b.vnew(xx, z)
            return left[key]
        return b.v(x, z)
    for i in range(N):
        for j in range(N):
            b.quad(-H + i * h, -H + j * h, -H + (i + 1) * h, -H + (j + 1) * h, v=vleft if i < N // 2 else None)
    return b
both("seam-exact", seam("exact"), grid(1))
both("seam-negzero", seam("negzero"), grid(1))
both("seam-ulp", seam("ulp"), grid(1))

# 12. far from the origin: vertex data offset by 1e4 in x and z, objects moved likewise
def offset_objs(d):
    out = []
    for name, mesh, node in objects():
        node = dict(node); t = node.get("translation", [0, 0, 0]); node["translation"] = [t[0] + d[0], t[1] + d[1], t[2] + d[2]]
        out.append((name, mesh, node))
    return out
D = (1e4, 0.0, 1e4)
def shift(m, d):
    p, t = m; return (p + np.array(d, np.float32)).astype(np.float32), t
g = grid(N, lo=-H + 1e4, hi=H + 1e4)  # vertices built at the offset (f32 rounded)
# x and z offset, built per axis: redo with z offset as well
b = Builder(); 
for i in range(N):
    for j in range(N):
        b.quad(1e4 - H + i * h, 1e4 - H + j * h, 1e4 - H + (i + 1) * h, 1e4 - H + (j + 1) * h)
both("far", b, shift(grid(1).mesh(), D), extra=offset_objs(D))
# and far in y (the plane at height 1e4)
D2 = (0.0, 1e4, 0.0)
both("far-y", Builder(), None, pinch=False) if False else None
save("far-y", shift(grid(N).mesh(), D2), extra=offset_objs(D2))
save("far-y-eq", shift(grid(1).mesh(), D2), extra=offset_objs(D2))

# nested: ground with a hole, an island in the hole, a hole in the island (rings of cells)
def nested(i, j):
    d = max(abs(i - 26 + 0.5), abs(j - 15 + 0.5))  # centred on cell corner (26,15)~ ball
    return not (2 < d < 4 or 5 < d < 7) and d >= 1
both("nested", grid(N, keep=nested), None)
# double-wound fan (winding number 2 outline)
def fan2(n=200, turns=2):
    b = Builder(); c = b.v(0.0, 0.0); ps = []
    for k in range(n + 1):
        th = 2 * math.pi * turns * k / n; r = 2.5 + 0.3 * k / n
        ps.append(b.vnew(np.float32(r * math.cos(th)), np.float32(r * math.sin(th))))
    for k in range(n): b.tri(c, ps[k], ps[k + 1])
    return b
both("fan2", fan2(), None)
# isolated T-junctions: one split cell; sparse split cells (no two within 2 cells)
both("tjunc-one", grid(N, split=lambda i, j: (i, j) == (26, 15)), grid(1))
both("tjunc-sparse", grid(N, split=lambda i, j: i % 3 == 1 and j % 3 == 1), grid(1))
