"""Non-finite coordinates in one ground vertex, in the binary buffer only: the accessor's
min/max are the finite vertices' (so the glTF JSON stays valid). Also OBJ files with 'nan'/'inf'."""
from lib import *
import json, ground_scenes
orig_dumps = json.dumps
def finite_minmax(doc, **kw):
    for a in doc.get("accessors", []):
        for k in ("min", "max"):
            if k in a: a[k] = [v if math.isfinite(v) else 0.0 for v in a[k]]
    return orig_dumps(doc, **kw)
ground_scenes.json.dumps = finite_minmax
for name, val in [("nan", float("nan")), ("inf", float("inf")), ("ninf", float("-inf"))]:
    p, t = grid(40).mesh(); p = p.copy(); p[820, 1] = val
    g = grid(40).mesh()
    # min/max of finite values for the ground: compute them from the clean grid
    save(f"bad2-{name}", (p, t))
    p, t = grid(40).mesh(); p = np.vstack([p, np.array([[val, 0, 0]], np.float32)])
    save(f"bad2-{name}-unused", (p, t))
    p, t = grid(1).mesh(); p = p.copy(); p[0, 0] = val; save(f"bad2-{name}-plain", (p, t))
# OBJ: ground 40x40 with one vertex y = nan / inf, plus a box
for name, val in [("nan", "nan"), ("inf", "inf")]:
    p, t = grid(40).mesh()
    with open(f"scenes/bad-{name}.obj", "w") as f:
        for k, q in enumerate(p):
            f.write(f"v {q[0]} {val if k == 820 else q[1]} {q[2]}\n")
        for a in t: f.write(f"f {a[0]+1} {a[1]+1} {a[2]+1}\n")
        bp, bt = box([0.5, 0.5, 0.5]); n0 = len(p)
        for q in bp: f.write(f"v {q[0]} {q[1]} {q[2]}\n")
        for a in bt: f.write(f"f {a[0]+1+n0} {a[1]+1+n0} {a[2]+1+n0}\n")
