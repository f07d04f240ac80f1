"""Finite but huge ground: x in [-3e38, 3e38] (f32 bounds' width overflows to inf), 2 and 3200 triangles."""
from lib import *
for name, n in [("huge-f32", 1), ("huge-f32-40", 40)]:
    p, t = grid(n).mesh(); p = p.copy(); p[:, 0] *= 1e38; p[:, 2] *= 1e37
    save(name, (p.astype(np.float32), t))
