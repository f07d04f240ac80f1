"""Earcut stress: comb and spiral grounds whose interior is cut finely enough that the outline
triangulation (about outline-many triangles) is accepted (needs fewer*2 <= triangles)."""
from lib import *
def comb(teeth=1250, cuts=8):
    b = Builder(); w = 2 * H / (2 * teeth); L = H - (-2.4)
    for i in range(2 * teeth):
        x0, x1 = -H + i * w, -H + (i + 1) * w
        b.quad(x0, -H, x1, -2.4)
        if i % 2 == 0:
            for k in range(cuts):
                b.quad(x0, -2.4 + L * k / cuts if k else -2.4, x1, -2.4 + L * (k + 1) / cuts if k + 1 < cuts else H)
    return b
def spiral(seg=2500, turns=10, r0=0.1, r1=2.9, cuts=4):
    b = Builder(); rows = []
    pitch = (r1 - r0) / turns; w = pitch * 0.5
    for k in range(seg + 1):
        th = 2 * math.pi * turns * k / seg; r = r0 + pitch * th / (2 * math.pi)
        c, s = math.cos(th), math.sin(th)
        rows.append([b.vnew(np.float32((r - w / 2 + w * q / cuts) * c), np.float32((r - w / 2 + w * q / cuts) * s)) for q in range(cuts + 1)])
    for k in range(seg):
        for q in range(cuts):
            a, bb, c, d = rows[k][q], rows[k][q + 1], rows[k + 1][q + 1], rows[k + 1][q]
            b.tri(a, bb, c); b.tri(a, c, d)
    return b
for name, g in [("comb2", comb()), ("spiral2", spiral())]:
    save(name, g.mesh()); add_pinch(g); save(name + "-pinch", g.mesh())
