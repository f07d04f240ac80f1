"""Scene helpers for the planar-occluder trial. Ground in y=0 (x,z), objects: box + ball."""
import sys, math
sys.path.insert(0, "/work/main/bench")
import numpy as np
from ground_scenes import box, sphere, write_glb, yaw, read_obj, standing

H = 3.0  # ground half-size (side 6)

def objects():
    return [
        ("box", box([0.5, 0.5, 0.5]), {"rotation": yaw(20), "translation": [0.15, 0.0, -1.0]}),
        ("ball", sphere(0.25), {"translation": [1.0, 0.25, -0.75]}),
    ]

class Builder:
    """Triangles from 2D (x, z) points, vertices shared by exact position (dict)."""
    def __init__(self):
        self.pos, self.idx, self.tris = [], {}, []
    def v(self, x, z, y=0.0):
        key = (float(np.float32(x)), float(np.float32(y)), float(np.float32(z)))
        if key not in self.idx:
            self.idx[key] = len(self.pos); self.pos.append(key)
        return self.idx[key]
    def vnew(self, x, z, y=0.0):  # always a new (duplicated) vertex
        self.pos.append((x, y, z)); return len(self.pos) - 1
    def tri(self, a, b, c):
        self.tris.append((a, b, c))
    def quad(self, x0, z0, x1, z1, v=None):
        v = v or self.v
        a, b, c, d = v(x0, z0), v(x1, z0), v(x1, z1), v(x0, z1)
        # wound so that the normal is +y: (a, c, b), (a, d, c) as ground_scenes.ground
        self.tri(a, c, b); self.tri(a, d, c)
    def mesh(self):
        return np.array(self.pos, np.float32), np.array(self.tris, np.uint32)

def grid(n, keep=lambda i, j: True, split=lambda i, j: False, lo=-H, hi=H):
    """n x n cells over [lo,hi]^2; keep(i,j) selects cells; split(i,j) cuts a cell into 4 quads."""
    b = Builder(); h = (hi - lo) / n
    for i in range(n):
        for j in range(n):
            if not keep(i, j):
                continue
            X = lambda k2: lo + k2 * (h / 2)  # half-steps from integers: exact sharing
            if split(i, j):
                for di in (0, 1):
                    for dj in (0, 1):
                        b.quad(X(2 * i + di), X(2 * j + dj), X(2 * i + di + 1), X(2 * j + dj + 1))
            else:
                b.quad(X(2 * i), X(2 * j), X(2 * i + 2), X(2 * j + 2))
    return b

def add_pinch(b, x=2.95, z=2.95, s=1e-3):
    """Two tiny triangles touching at one corner: a pinch that makes outline_triangulation refuse."""
    c = b.v(x, z)
    b.tri(b.v(x - s, z - s), c, b.v(x, z - s))  # winding irrelevant
    b.tri(c, b.v(x + s, z + s), b.v(x + s, z))
    return b

def save(name, ground_mesh, extra=None, ground_node=None):
    objs = [("ground", ground_mesh, ground_node or {})] + (extra if extra is not None else objects())
    write_glb(f"/tmp/planar-trial/scenes/{name}.glb", objs)
    p, t = ground_mesh
    print(f"{name}: ground {len(p)} verts {len(t)} tris")
