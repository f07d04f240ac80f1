import numpy as np, sys
def readply(path):
    d = open(path, "rb").read(); i = d.index(b"end_header\n") + 11
    hdr = d[:i].decode().split("\n"); nv = int([l for l in hdr if l.startswith("element vertex")][0].split()[2])
    props = [l.split()[2] for l in hdr if l.startswith("property float")]
    dt = np.dtype([(p, "<f4") for p in props] + [("r", "u1"), ("g", "u1"), ("b", "u1")])
    return np.frombuffer(d, dt, count=nv, offset=i)
if __name__ == "__main__":
    v = readply(sys.argv[1]); print(len(v), "NaN vis:", np.isnan(v["visibility"]).sum(), "NaN pos:", np.isnan(v["x"]).sum(), "vis range", v["visibility"].min(), v["visibility"].max())
