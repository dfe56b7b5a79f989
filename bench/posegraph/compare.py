#!/usr/bin/env python3
"""GTSAM Levenberg-Marquardt vs seachange-graph on standard 3-D pose graphs, same run.

usage: compare.py SOLVER_BINARY DATA_DIR [--repeat N] [--rel-tol X]
Prints a markdown table: final cost and wall time (best of N) for each, and the ratios.
Our final cost is also re-evaluated by GTSAM on our output file (independent check).
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import gtsam

DATASETS = [
    ("sphere2500", "odometry"),
    ("torus3D", "chordal"),
    ("parking-garage", "odometry"),
    ("smallGrid3D", "odometry"),
]


def gtsam_run(path, init):
    graph, initial = gtsam.readG2o(path, True)
    keys = sorted(initial.keys())
    first = keys[0]
    g = gtsam.NonlinearFactorGraph(graph)
    g.add(gtsam.PriorFactorPose3(first, initial.atPose3(first), gtsam.noiseModel.Diagonal.Sigmas([1e-6] * 6)))
    t0 = time.perf_counter()
    if init == "chordal":
        start = gtsam.InitializePose3.initialize(g)
    else:
        start = initial
    params = gtsam.LevenbergMarquardtParams()
    opt = gtsam.LevenbergMarquardtOptimizer(g, start, params)
    result = opt.optimize()
    wall = time.perf_counter() - t0
    return graph, graph.error(result), wall, opt.iterations()


def ours_run(binary, path, init, out, extra=()):
    p = subprocess.run([binary, path, out, "--init", init, "--json", *extra], capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    binary, data = sys.argv[1], sys.argv[2]
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 3
    # --rel-tol X: our stopping rule (relative cost decrease); GTSAM's default is 1e-5
    extra = ["--rel-tol", sys.argv[sys.argv.index("--rel-tol") + 1]] if "--rel-tol" in sys.argv else []
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, init in DATASETS:
            path = os.path.join(data, name + ".g2o")
            if not os.path.exists(path):
                print(f"skip {name}: {path} absent", file=sys.stderr)
                continue
            g_best, o_best = None, None
            for _ in range(repeat):
                graph, g_cost, g_wall, g_it = gtsam_run(path, init)
                out = os.path.join(tmp, name + ".out.g2o")
                o = ours_run(binary, path, init, out, extra)
                if g_best is None or g_wall < g_best[1]:
                    g_best = (g_cost, g_wall, g_it)
                if o_best is None or o["wall_s"] < o_best["wall_s"]:
                    o_best = o
                # independent check of our cost convention: GTSAM evaluates our output
                _, ours_vals = gtsam.readG2o(out, True)
                o_best["gtsam_eval"] = graph.error(ours_vals)
            rows.append((name, init, g_best, o_best))
    print(f"gtsam {getattr(gtsam, '__version__', '4.3.0')}; times: best of {repeat}, init + optimisation, no file I/O; our args {extra}")
    print()
    print("| dataset | init | GTSAM cost | GTSAM s (iters) | seachange cost | (GTSAM-evaluated) | seachange s (iters) | rel. cost diff | speed-up |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, init, (gc, gw, gi), o in rows:
        rel = (o["final_cost"] - gc) / gc if gc > 0 else float("nan")
        print(
            f"| {name} | {init} | {gc:.6f} | {gw:.3f} ({gi}) | {o['final_cost']:.6f} | {o['gtsam_eval']:.6f} | "
            f"{o['wall_s']:.3f} ({o['iterations']}) | {rel:+.2e} | {gw / o['wall_s']:.2f}x |"
        )


if __name__ == "__main__":
    main()
