#!/usr/bin/env python3
"""Absolute-sigma calibration and merge accuracy over the seeded demo runs.

usage: nees.py OUT/seed_*/out   (folders holding evaluation.json and evaluation_relative.json)

Per navigation method: the mean over all sessions of each session's time-averaged horizontal
NEES (one chi-square(2) draw per session, since a session's absolute error is dominated by its
constant georeferencing error), with the two-sided 99 % band of chi-square(2K)/K for K sessions
(Wilson-Hilferty). Per method: the worst relative offset between any two sessions' mean
navigation errors (how far apart their maps sit), median and max over runs.
"""
import json
import math
import sys
from pathlib import Path


def chi2_band(k):
    dof = 2 * k
    z = 2.5758293035489004
    q = lambda s: dof * (1 - 2 / (9 * dof) + s * z * math.sqrt(2 / (9 * dof))) ** 3
    return q(-1) / k, q(1) / k


def main(dirs):
    nees, rel = {}, {}
    links, rel_cal = [], []
    for d in dirs:
        d = Path(d)
        try:
            ev = json.loads((d / "evaluation.json").read_text())
            rv = json.loads((d / "evaluation_relative.json").read_text())
        except (OSError, ValueError):
            continue
        for s in ev:
            for m, n in (s.get("navigation") or {}).items():
                v = n.get("horizontal_nees_mean")
                if v is not None and math.isfinite(v):
                    nees.setdefault(m, []).append(v)
        worst = {}
        for r in rv:
            if r.get("horizontal_nees") is not None:
                rel_cal.append((r["horizontal_nees"], r.get("vertical_z")))
            m = r["method"]
            h, v = r["horizontal_m"], r["vertical_m"]
            o = r.get("overlap_horizontal_m")
            w = worst.get(m, (0.0, 0.0, None))
            o = w[2] if o is None else max(o, w[2] or 0.0)
            worst[m] = (max(w[0], h), max(w[1], v), o)
        for m, w in worst.items():
            rel.setdefault(m, []).append(w)
        try:
            links.append(json.loads((d / "evaluation_links.json").read_text()))
        except (OSError, ValueError):
            pass
    print("method   sessions  mean NEES  99 % band         fraction > 9.21 (99 % of chi2(2))")
    for m in sorted(nees):
        v = nees[m]
        lo, hi = chi2_band(len(v))
        mean = sum(v) / len(v)
        tail = sum(1 for x in v if x > 9.21) / len(v)
        ok = "in" if lo <= mean <= hi else "OUT"
        print(f"{m:8} {len(v):8d} {mean:10.2f}  [{lo:.2f}, {hi:.2f}] {ok:3}  {tail:.1%}")
    print()
    print("method   runs  worst pair horizontal m (median / max)   vertical cm (median / max)"
          "   over the overlap m (median / max)")
    for m in sorted(rel):
        h = sorted(x[0] for x in rel[m])
        v = sorted(x[1] for x in rel[m])
        o = sorted(x[2] for x in rel[m] if x[2] is not None)
        med = lambda a: a[len(a) // 2]
        over = f"{med(o):8.4f} / {o[-1]:8.4f} ({len(o)} runs)" if o else "-"
        print(f"{m:8} {len(h):5d}  {med(h):8.4f} / {h[-1]:8.4f}                  "
              f"{100 * med(v):6.2f} / {100 * v[-1]:6.2f}                 {over}")
    print_relative(rel_cal)
    print_links(links)


def print_relative(cal):
    """The merged pairs against merge/relative.csv (evaluate's nees_h and z_v)."""
    if not cal:
        return
    h = [c[0] for c in cal]
    z = sorted(c[1] for c in cal if c[1] is not None)
    lo, hi = (x / 2 for x in chi2_band(len(h)))  # NEES / 2: mean 1 when calibrated
    print()
    print(f"merged session pairs vs merge/relative.csv: {len(h)} pairs, mean relative NEES "
          f"{sum(h) / len(h):.2f} (99 % band [{lo:.2f}, {hi:.2f}]), beyond 9.21: "
          f"{sum(1 for x in h if 2 * x > 9.21)}; depth-bias difference |z| median "
          f"{z[len(z) // 2] if z else float('nan'):.2f}, max {z[-1] if z else float('nan'):.2f}, "
          f"beyond 3: {sum(1 for x in z if x > 3)}")


def print_links(links):
    if not links:
        return
    acc = sum(l["accepted"] for l in links)
    beyond = sum(l["accepted_beyond_3sigma"] for l in links)
    rej = sum(l["links"] - l["accepted"] for l in links)
    nees = [l["accepted_nees_mean"] for l in links if l["accepted"]]
    med = sorted(l["accepted_error_median_m"] for l in links if l["accepted"])
    print()
    print(f"merge submap links over {len(links)} runs: {sum(l['links'] for l in links)} considered, "
          f"{acc} accepted, {rej} rejected by the gate; accepted beyond 3 sigma of truth: "
          f"{beyond} ({100 * beyond / max(acc, 1):.2f} %); per-run mean link NEES "
          f"{sum(nees) / max(len(nees), 1):.2f}; median |error| {med[len(med) // 2] if med else float('nan'):.4f} m")
    ground = [l["changed_ground"] for l in links if l.get("changed_ground")]
    if ground:
        on = sum(g["on_changed_ground"] for g in ground)
        prot = sum(g["rejected"] + g["masked"] for g in ground)
        full = sum(g["fully_masked"] for g in ground)
        worst = max(g["worst_unmasked_changed_share"] for g in ground)
        low = min(g["protected_fraction"] for g in ground if g["on_changed_ground"])
        print(f"links on truly changed ground (>= 5 cm): {on} of {sum(g['links_scored'] for g in ground)} "
              f"scored; protected (rejected or >= 95 % of changed cells masked) {prot} "
              f"({100 * prot / max(on, 1):.1f} %, worst run {100 * low:.1f} %), every changed cell "
              f"masked {full}; worst unmasked changed share of an accepted link {100 * worst:.2f} %")


if __name__ == "__main__":
    main(sys.argv[1:])
