"""Tilted walls of many triangles beside the objects, with a plain ground; -eq: the wall in 2 triangles."""
from lib import *
def rot(deg_yaw, deg_tilt):
    a, t = math.radians(deg_yaw), math.radians(deg_tilt)
    Ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    return Ry @ Rx
def wall_mesh(cuts, R, t):
    # wall in local x (width 3) and y (height 2): grid in the (x, z) plane, then z -> y
    p, tr = grid(cuts, lo=-1.5, hi=1.5).mesh() if cuts > 1 else grid(1, lo=-1.5, hi=1.5).mesh()
    q = np.stack([p[:, 0], p[:, 2] / 1.5 + 1.0, np.zeros(len(p))], -1)  # x, y in [0,2], z = 0
    q = q @ R.T + np.array(t)
    return q.astype(np.float32), tr
R = rot(20, 15); T = [0.3, 0.0, -1.6]
for name, cuts in [("wall", 40), ("wall-eq", 1)]:
    save(name, grid(1).mesh(), extra=objects() + [("wall", wall_mesh(cuts, R, T), {})])
# the same wall, its vertices exact (axis-aligned grid), tilted by the node's rotation
def quat(R):
    w = math.sqrt(max(0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    return [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
for name, cuts in [("wall-node", 40), ("wall-node-eq", 1)]:
    save(name, grid(1).mesh(), extra=objects() + [("wall", wall_mesh(cuts, np.eye(3), [0, 0, 0]), {"rotation": quat(R), "translation": T})])
g = wall_mesh(40, R, T); b = Builder(); b.pos = [tuple(map(float, x)) for x in g[0]]; b.tris = [tuple(map(int, x)) for x in g[1]]
def wall_pinch_mesh(cuts, R, t, pinch=True, jitter=False):
    b = grid(cuts, lo=-1.5, hi=1.5)
    if pinch: add_pinch(b, x=1.45, z=1.45)
    p, tr = b.mesh()
    q = np.stack([p[:, 0], p[:, 2] / 1.5 + 1.0, np.zeros(len(p))], -1) @ R.T + np.array(t)
    return q.astype(np.float32), tr
save("wall-pinch", grid(1).mesh(), extra=objects() + [("wall", wall_pinch_mesh(40, R, T), {})])
save("wall-node-pinch", grid(1).mesh(), extra=objects() + [("wall", wall_pinch_mesh(40, np.eye(3), [0, 0, 0]), {"rotation": quat(R), "translation": T})])
# wall with 8 cuts (128 tris) and 2 cuts (8 tris, kept as is)
save("wall-c2", grid(1).mesh(), extra=objects() + [("wall", wall_pinch_mesh(2, R, T, pinch=False), {})])
save("wall-c8", grid(1).mesh(), extra=objects() + [("wall", wall_pinch_mesh(8, R, T, pinch=False), {})])
