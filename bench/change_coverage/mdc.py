"""MDC injection check over seeded runs: per pair, method and block scale, the mean (and
worst) fraction of stable blocks detected at the MDC and at half of it (budget_<m>.json's
`multiscale`), beside z_s and the Gaussian expectation.
usage: python3 mdc.py SEED_DIR/budgets ...   (run.sh calls it)"""
import glob
import json
import sys
from collections import defaultdict

rows = defaultdict(list)
for d in sys.argv[1:]:
    for path in sorted(glob.glob(f"{d}/*/budget_*.json")):
        pair = path.split("/")[-2]
        method = path.split("budget_")[-1][: -len(".json")]
        for t in json.load(open(path)).get("multiscale", []):
            rows[(pair, method, t["scale_m"])].append(t)
if not rows:
    print("mdc.py: no budgets found (run.sh keeps them from this version on)")
    sys.exit(0)
print("| pair | method | scale m | runs | z_s | median MDC cm | at MDC (min) | at MDC/2 (max) | expected at MDC/2 |")
print("|---|---|---|---|---|---|---|---|---|")
for (pair, method, scale), ts in sorted(rows.items()):
    mean = lambda k: sum(t[k] for t in ts) / len(ts)
    print(
        f"| {pair} | {method} | {scale:.2f} | {len(ts)} | {mean('z_threshold'):.2f} | "
        f"{100 * mean('mdc_median_m'):.2f} | {100 * mean('detected_at_mdc'):.1f} % "
        f"({100 * min(t['detected_at_mdc'] for t in ts):.1f}) | "
        f"{100 * mean('detected_at_half_mdc'):.1f} % "
        f"({100 * max(t['detected_at_half_mdc'] for t in ts):.1f}) | "
        f"{100 * mean('expected_at_half_mdc'):.1f} % |"
    )
