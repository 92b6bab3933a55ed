#!/usr/bin/env python3
"""Sequence figures (issue 18, BENCHMARKS.md "Sequences"): graphs/turntable.ron (an orbit camera
turning 0.5 degrees a frame, 12 frames, coherent keyframes, regions coloured by surface patch) on
each model, without a cache, then the project's own measure on the pictures it wrote:

    regionink flicker --lines DIR/lines_{frame:04}.png --kept DIR/after_lines_{frame:04}.png \\
        --fills DIR/styled_{frame:04}.png --frames 0..12 --json

Per model: the extracted and kept lines' mean change, the flicker ratio, the fills' colour
change, the whole shot's wall clock and peak memory (the `regionink run` process's own, from
wait4), and the cost per frame after the first (the report's node seconds at frames 1..12,
keyframe 12 included, over 11). With --alone, the shot again with every frame simplified alone
(`optimize.keyframe_stride=0`, `prefilter.keyframe_stride=0`), and threshold's kept curves per frame against it (the bar: within
20 %), worst and mean.

    cargo build --release && python3 benches/turntable.py target/release/regionink [MODEL ...] [--alone]
        [--set NODE.PARAM=VALUE ...] [--keep DIR] [--starts A,B,...]

With --starts, the shot is run from each starting azimuth (degrees; the camera then turns
`A + 0.5 * frame`) and the table gives the flicker ratio and fill colour change from each, with
their mean and worst: one shot's ratio moves by a tenth with small changes to how a few
priorities are decided (BENCHMARKS.md, eighth session), so compare changes over several starts.

MODEL is a folder name of ../shared/models (all that have a mesh when none is given).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MODELS = REPO.parent / "shared" / "models"
MESH = (".glb", ".gltf", ".obj")


def model_file(name):
    folder = MODELS / name
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH) if folder.is_dir() else []
    return files[0] if files else None


def shot(binary, model, out, extra):
    """Runs the turntable on `model`, its pictures in `out`; returns (report, seconds, peak MB)."""
    out.mkdir(parents=True, exist_ok=True)
    report = out / "report.json"
    sets = {
        "model.path": str(model),
        "lines_png.path": f"{out}/lines_{{frame:04}}.png",
        "after_lines_png.path": f"{out}/after_lines_{{frame:04}}.png",
        "styled.png": f"{out}/styled_{{frame:04}}.png",
        "styled.svg": f"{out}/styled_{{frame:04}}.svg",
        "shot.path": f"{out}/shot.png",
    }
    command = [binary, "run", str(REPO / "graphs" / "turntable.ron"), "--no-cache", "--quiet", "--report", str(report)]
    for key, value in sets.items():
        command += ["--set", f"{key}={value}"]
    for value in extra:
        command += ["--set", value]
    start = time.monotonic()
    child = subprocess.Popen(command)
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.monotonic() - start
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(command)}: exit {os.waitstatus_to_exitcode(status)}")
    with open(report) as f:
        return json.load(f), seconds, usage.ru_maxrss / 1024


def flicker(binary, out):
    command = [binary, "flicker", "--json", "--frames", "0..12"]
    command += ["--lines", f"{out}/lines_{{frame:04}}.png", "--kept", f"{out}/after_lines_{{frame:04}}.png"]
    command += ["--fills", f"{out}/styled_{{frame:04}}.png"]
    return json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)


def per_frame(report):
    seconds = sum(n["seconds"] for n in report["nodes"] if n.get("frame", 0) != 0 and not n["cached"])
    return seconds / 11


def kept_curves(report):
    kept = {}
    for n in report["nodes"]:
        if n["name"] == "threshold" and isinstance(n.get("summary"), dict):
            kept[n["frame"]] = n["summary"].get("kept_original_curves")
    return kept


def main():
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("binary")
    args.add_argument("models", nargs="*")
    args.add_argument("--alone", action="store_true", help="also run every frame alone and compare kept curves")
    args.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE", help="passed to every run")
    args.add_argument("--keep", metavar="DIR", help="write the pictures under DIR (kept) instead of a temporary folder")
    args.add_argument("--starts", metavar="A,B,...", help="run the shot from each starting azimuth (degrees)")
    a = args.parse_args()
    if not MODELS.is_dir():
        sys.exit(f"{MODELS} is missing: the turntable bench reads the shared models")
    names = a.models or sorted(p.name for p in MODELS.iterdir() if model_file(p.name))
    binary = str(Path(a.binary).resolve())
    if a.starts:
        return starts(binary, names, [float(x) for x in a.starts.split(",")], a)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.keep).resolve() if a.keep else Path(tmp)
        rows = []
        for name, model in models(names):
            report, seconds, peak = shot(binary, model, root / name, a.set)
            f = flicker(binary, root / name)
            row = [name, f"{f['lines_mean']:.4f}", f"{f['kept_mean']:.4f}", f"{f['ratio']:.2f}", f"{f['fill_mean']:.4f}"]
            row += [f"{seconds:.1f} s", f"{per_frame(report):.2f} s", f"{peak:.0f} MB"]
            if a.alone:
                alone, _, _ = shot(binary, model, root / f"{name}-alone", a.set + ["optimize.keyframe_stride=0", "prefilter.keyframe_stride=0"])
                coherent, solo = kept_curves(report), kept_curves(alone)
                diffs = [(coherent[k] - solo[k]) / solo[k] for k in coherent if solo.get(k)]
                worst = max(diffs, key=abs) if diffs else 0.0
                row += [f"{100 * worst:+.1f} % ({100 * sum(diffs) / max(len(diffs), 1):+.1f} %)"]
            rows.append(row)
            print(" | ".join(row), file=sys.stderr, flush=True)
    head = ["model", "extracted lines' change", "kept lines' change", "flicker ratio", "fill colour change"]
    head += ["whole shot", "per frame after the first", "peak"] + (["kept curves vs alone, worst (mean)"] if a.alone else [])
    table(head, rows)


def models(names):
    """(name, mesh file) of each model folder named, or exit when one has no mesh."""
    for name in names:
        model = model_file(name)
        if model is None:
            sys.exit(f"no mesh in {MODELS / name}")
        yield name, model


def table(head, rows):
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(row) + " |")

def starts(binary, names, azimuths, a):
    """The shot from each starting azimuth: per model, the ratio and fill change from each, their mean and worst."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.keep).resolve() if a.keep else Path(tmp)
        rows = []
        for name, model in models(names):
            ratios, fills = [], []
            for azimuth in azimuths:
                out = root / f"{name}-from-{azimuth:g}"
                turn = f'camera.azimuth=Expr("{azimuth:g} + 0.5 * frame")'
                shot(binary, model, out, a.set + [turn])
                f = flicker(binary, out)
                ratios.append(f["ratio"])
                fills.append(f["fill_mean"])
            row = [name] + [f"{r:.2f} ({c:.4f})" for r, c in zip(ratios, fills)]
            row += [f"{sum(ratios) / len(ratios):.3f}", f"{max(ratios):.2f}", f"{sum(fills) / len(fills):.4f}"]
            rows.append(row)
            print(" | ".join(row), file=sys.stderr, flush=True)
    head = ["model"] + [f"from {x:g} degrees: ratio (fill change)" for x in azimuths]
    table(head + ["mean ratio", "worst ratio", "mean fill change"], rows)

if __name__ == "__main__":
    main()
