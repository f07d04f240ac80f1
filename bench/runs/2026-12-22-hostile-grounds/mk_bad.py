"""Non-finite coordinates in one ground vertex (40x40 grid ground): NaN, +inf, -inf; and in an unused ground vertex."""
from lib import *
for name, val in [("nan", float("nan")), ("inf", float("inf")), ("ninf", float("-inf"))]:
    p, t = grid(40).mesh(); p = p.copy(); p[820, 1] = val  # an interior vertex's y
    save(f"bad-{name}", (p, t))
    p, t = grid(40).mesh(); p = np.vstack([p, np.array([[val, 0, 0]], np.float32)])
    save(f"bad-{name}-unused", (p, t))
p, t = grid(1).mesh(); p = p.copy(); p[0, 0] = float("nan"); save("bad-nan-plain", (p, t))
