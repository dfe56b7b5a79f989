"""Aggregate evaluation_change.json files of seeded runs: volume-uncertainty coverage.

usage: coverage.py FILE...   (one evaluation_change.json per seed)
For each pair and method: runs, mean detected (>= 10 cm) and false-change fractions, and for
the removed and added volumes the mean error, the RMS of z = (estimate - truth) / sigma, and
the fraction of runs where truth lies within 1 sigma and within 1.96 sigma of the estimate;
"false m3" is the |change| volume on cells flagged where the truth did not change; "subtle"
the mean fraction of 1.5-10 cm cells flagged with the right sign. Volumes are given twice:
per-cell thresholded ("cell") and region-based over all scales ("regions").
"""
import json
import math
import sys
from collections import defaultdict


def mean(v):
    v = [x for x in v if x is not None]
    return sum(v) / len(v) if v else float("nan")


def main(paths):
    rows = defaultdict(list)
    for p in paths:
        for r in json.load(open(p)):
            rows[(r["pair"], r["method"])].append(r)
    print(f"{len(paths)} runs")
    head = ("pair", "method", "n", "detected", "subtle", "false", "false max", "false m3", "vol", "err m3", "err %", "rms z", "in 1σ", "in 1.96σ")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for (pair, method), rs in sorted(rows.items()):
        for vol, kind in (("removed", ""), ("added", ""), ("removed", "_region"), ("added", "_region")):
            errs, rel, zs, in1, in2 = [], [], [], 0, 0
            for r in rs:
                est, sig, true = r.get(f"{vol}{kind}_m3"), r.get(f"{vol}{kind}_sigma_m3"), r[f"true_{vol}_m3"]
                if est is None or sig is None or true is None:
                    continue
                e = est - true
                errs.append(e)
                if true > 0.05:
                    rel.append(abs(e) / true)
                z = e / sig if sig > 0 else (0.0 if e == 0 else math.inf)
                zs.append(z)
                in1 += abs(z) <= 1.0
                in2 += abs(z) <= 1.96
            n = len(zs)
            if n == 0:
                continue
            rmsz = math.sqrt(sum(z * z for z in zs) / n)
            det = mean([r["detected_fraction"] for r in rs])
            fal = mean([r["false_change_fraction"] for r in rs])
            fmax = max(r["false_change_fraction"] for r in rs)
            sub = mean([r.get("subtle_detected_fraction") for r in rs])
            fm3 = mean([r.get("false_change_m3") for r in rs])
            print(
                f"| {pair} | {method} | {n} | {100*det:.1f} % | {100*sub:.1f} % | {100*fal:.2f} % | {100*fmax:.2f} % | {fm3:.3f} | "
                f"{vol} {'regions' if kind else 'cell'} | {mean(errs):+.3f} | {100*mean(rel):.1f} % | {rmsz:.2f} | {100*in1/n:.0f} % | {100*in2/n:.0f} % |"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
