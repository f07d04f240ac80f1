"""Min–max tables over several `aokit bench conformance --json` runs: RMSE per method, receiver
kind and class (one figure where the runs agree to 0.0005; "(limit)" for a known limit, "FAIL"
for a failure in any run), then seconds per cell. Usage: conformance_summary.py RUN.json..."""
import json
import sys

runs = [json.load(open(p)) for p in sys.argv[1:]]
classes, rows = [], []
for cell in runs[0]:
    if cell["class"] not in classes:
        classes.append(cell["class"])
    key = (cell["method"], cell["receivers"])
    if key not in rows:
        rows.append(key)
# Reference first, then the order of the first run.
kinds = ["vertices", "points", "pixels"]
rows.sort(key=lambda k: (k[0] in ("fields", "grid"), kinds.index(k[1]), k[0] != "reference"))


def cells(method, kind, cls):
    return [c for run in runs for c in run
            if c["method"] == method and c["receivers"] == kind and c["class"] == cls]


def table(value, fmt, verdicts):
    head = "| method | receivers | " + " | ".join(classes) + " |"
    print(head)
    print("|" + "---|" * (len(classes) + 2))
    for method, kind in rows:
        out = []
        for cls in classes:
            cs = cells(method, kind, cls)
            if not cs:
                out.append("—")
                continue
            vs = [value(c) for c in cs]
            lo, hi = min(vs), max(vs)
            s = fmt(lo) if fmt(lo) == fmt(hi) or hi - lo < 0.0005 else f"{fmt(lo)}–{fmt(hi)}"
            if verdicts:
                got = {c["verdict"] for c in cs}
                if got & {"fail", "undeclared"}:
                    s += " **FAIL**"
                elif "known limit" in got:
                    s += " (limit)"
            out.append(s)
        print(f"| {method} | {kind} | " + " | ".join(out) + " |")


table(lambda c: c["rmse"], lambda v: f"{v:.3f}", True)
print()
print(f"Seconds per cell (preparation and evaluation), min–max over the {len(runs)} runs:")
print()
table(lambda c: c["seconds"], lambda v: f"{v:.2f}", False)
