import json, sys, os, re
for n in sys.argv[1:]:
    t = open(f"out/{n}.time").read() if os.path.exists(f"out/{n}.time") else ""
    rc = re.search(r"Exit status: (\d+)", t); wall = re.search(r"Elapsed.*: (\S+)", t); rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", t)
    s = f"{n:24s} rc={rc.group(1) if rc else '?'} wall={wall.group(1) if wall else '?'} rss={int(rss.group(1))//1024 if rss else '?'}MB"
    try:
        j = json.load(open(f"out/{n}.json"))
        for r in j["rows"]:
            s += f" | {r['method']}: rmse {r['rmse']:.5f} max {r['max_abs']:.4f} eval {r['evaluate_s']:.3f}s mem {r['memory_bytes']}"
    except Exception as e:
        s += f" | no json ({type(e).__name__})"
    print(s)
