"""Big grounds: 1000 x 1000 quads (2M triangles); 300 x 300 (180k) with a pinch (fallback path)."""
from lib import *
from ground_scenes import ground
save("big2m", ground(6.0, 1000))
p, t = ground(6.0, 300)
b = Builder(); b.pos = [tuple(map(float, x)) for x in p]; b.idx = {k: i for i, k in enumerate(b.pos)}; b.tris = [tuple(map(int, x)) for x in t]
add_pinch(b); save("big180k-pinch", b.mesh())
save("big180k", (p, t))
