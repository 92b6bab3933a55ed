#!/usr/bin/env python3
"""Counts of lines and regions before and after simplification, per model and setting.

Runs graphs/simplify.ron (and, with --ablations / --sweeps, the figure 9 ablations and the
figure 10 / 11 sweeps) on every model in ../shared/models through the release binary and prints
a Markdown table built from the run reports:

    cargo build --release
    python3 scripts/simplify_table.py [--ablations] [--sweeps] [--models spot,Duck]

"before" is the prefiltered map (`prefilter`: curves, regions); the planar map's own counts are
in the first columns. "after" is `threshold`'s rebuilt map (kept curves that meet at degree-2
vertices counted as one, SPEC 6).
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS_DIR = os.path.join(ROOT, "..", "shared", "models")
# The one list of reference models lives in nodes/scene/src/reference.rs.
with open(os.path.join(ROOT, "nodes", "scene", "src", "reference.rs")) as _f:
    MODELS = re.findall(r'\(\s*"([^"]+)",\s*"([^"]+)"\s*\)', _f.read().split("REFERENCE_MODELS", 1)[1].split("];", 1)[0])
BIN = os.path.join(ROOT, "target", "release", "regionink")


def run(graph, model_path, sets, out_dir):
    report = os.path.join(out_dir, "report.json")
    cmd = [BIN, "run", os.path.join(ROOT, "graphs", graph), "--quiet", "--report", report,
           "--set", f"model.path={model_path}"]
    for s in sets:
        cmd += ["--set", s]
    t = time.time()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    elapsed = time.time() - t
    with open(report) as f:
        nodes = json.load(f)["nodes"]
    return {n["name"]: n for n in nodes}, elapsed


def counts(nodes, name):
    s = nodes[name]["summary"]
    return s.get("curves"), s.get("regions")


def ratio(a, b):
    return f"{a / b:.1f}x" if a and b else "-"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument("--sweeps", action="store_true")
    ap.add_argument("--models", default="")
    args = ap.parse_args()
    wanted = set(filter(None, args.models.split(",")))
    if not os.path.isdir(MODELS_DIR):
        sys.exit(f"{MODELS_DIR} is absent")
    rows = []
    settings = [("simplify.ron", "alpha 35 (defaults)", [], "threshold", "prefilter", "optimize")]
    if args.ablations:
        for node, label in [("a_no_grouping", "9a: no grouping, P + D"), ("b_pd_only", "9b: P + D"),
                            ("c_depth_only", "9c: R_Delta + D"), ("d_area_only", "9d: R_A + D"),
                            ("e_all", "9e: all terms")]:
            pre = "planar_map" if node == "a_no_grouping" else "prefilter"
            settings.append(("ablations.ron", label, [], f"{node}_threshold", pre, node))
    if args.sweeps:
        for a in [5, 15, 35, 55, 75]:
            settings.append(("alpha_sweep.ron", f"alpha {a}", [], f"optimize_{a}_threshold", f"prefilter_{a}", f"optimize_{a}"))
        for node, v in [("optimize_v05", "0.5"), ("optimize_v1", "1"), ("optimize_v2", "2")]:
            settings.append(("v_sweep.ron", f"v {v}", [], f"{node}_threshold", "prefilter", node))
    print("| model | setting | planar map curves / regions | before: curves / regions | after: curves / regions | curves cut vs map (vs before) | regions cut vs map (vs before) |")
    print("|---|---|---|---|---|---|---|")
    cache = {}
    for name, rel in MODELS:
        if wanted and name not in wanted:
            continue
        path = os.path.abspath(os.path.join(MODELS_DIR, rel))
        for graph, label, sets, after, before, opt in settings:
            key = (graph, name)
            if key not in cache:
                with tempfile.TemporaryDirectory() as d:
                    cache[key] = run(graph, path, sets, d)
            nodes, _ = cache[key]
            c0, r0 = counts(nodes, "planar_map")
            c1, r1 = counts(nodes, before)
            c2, r2 = counts(nodes, after)
            print(f"| {name} | {label} | {c0} / {r0} | {c1} / {r1} | {c2} / {r2} | {ratio(c0, c2)} ({ratio(c1, c2)}) "
                  f"| {ratio(r0, r2)} ({ratio(r1, r2)}) |", flush=True)


if __name__ == "__main__":
    main()
