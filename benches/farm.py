#!/usr/bin/env python3
"""The farm's figures (BENCHMARKS.md "Farm"): the catalogue of graphs/catalogue.jobs.ron (every
model of ../shared/models from ten sides, 100 tasks) run

  1. by one process, a fresh cache;
  2. by two processes on the two cores (--shard 0/2 and 1/2), one fresh cache between them;
  3. the same without a disk cache, each process on its own (what sharing the cache saves:
     the views of one model, split between the processes, share its loading);
  4. by a Slurm array of two tasks on the local cluster (scripts/slurm/local-cluster.sh), a
     fresh cache (skipped without sbatch);
  5. again by one process once everything is cached (--force): the overhead of a cached task.

Each in a fresh copy of graphs/ under a temporary folder; tasks per minute, wall clock.

    cargo build --release && python3 benches/farm.py target/release/regionink [--tasks N]
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def fresh(root: Path, name: str, tasks: int) -> Path:
    """A copy of graphs/ (the catalogue graph and its jobs file, cut to `tasks` jobs)."""
    work = root / name / "graphs"
    work.mkdir(parents=True)
    shutil.copy(REPO / "graphs/catalogue.ron", work)
    text = (REPO / "graphs/catalogue.jobs.ron").read_text()
    lines = text.splitlines()
    jobs = [i for i, l in enumerate(lines) if l.strip().startswith("(name:")]
    keep = set(jobs[:tasks])
    lines = [l for i, l in enumerate(lines) if i not in jobs or i in keep]
    # Model paths are relative to graphs/: point them at ../shared from here.
    shared = (REPO.parent / "shared").resolve()
    body = "\n".join(lines).replace("../../shared", str(shared))
    (work / "catalogue.jobs.ron").write_text(body)
    return work


def run(cmds, cwd: Path, env=None) -> float:
    start = time.monotonic()
    procs = [subprocess.Popen(c, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for c in cmds]
    for p in procs:
        _, err = p.communicate()
        if p.returncode != 0:
            sys.exit(f"{p.args} failed ({p.returncode}): {err.decode()[-2000:]}")
    return time.monotonic() - start


def node_seconds(reports: Path):
    """(seconds of nodes that ran, node runs cached) over every report."""
    ran, cached = 0.0, 0
    for f in reports.glob("*.json"):
        r = json.loads(f.read_text())
        for n in r["nodes"]:
            if n["status"] == "ran":
                ran += n["seconds"]
            elif n["status"] == "cached":
                cached += 1
    return ran, cached


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--tasks", type=int, default=100)
    ap.add_argument("--skip-slurm", action="store_true")
    a = ap.parse_args()
    binary = str(Path(a.binary).resolve())
    root = Path(tempfile.mkdtemp(prefix="regionink-farm-"))
    batch = [binary, "batch", "catalogue.jobs.ron", "--quiet"]
    rows = []

    def row(label, seconds, work):
        ran, cached = node_seconds(work / "out/catalogue/reports")
        rows.append((label, seconds, a.tasks / seconds * 60, ran, cached))
        print(f"{label}: {seconds:.1f} s, {a.tasks / seconds * 60:.1f} tasks/min "
              f"(node seconds ran {ran:.1f}, node runs cached {cached})", flush=True)

    w = fresh(root, "one", a.tasks)
    row("1 process, fresh cache", run([batch], w), w)
    cached_dir = w
    two = lambda extra: [batch + ["--shard", f"{i}/2", "--threads", "1"] + extra for i in range(2)]
    w = fresh(root, "two", a.tasks)
    row("2 processes (--shard 0/2, 1/2), one shared cache", run(two([]), w), w)
    w = fresh(root, "nocache", a.tasks)
    row("2 processes, no disk cache (each its own memory)", run(two(["--no-cache"]), w), w)
    if not a.skip_slurm and shutil.which("sbatch"):
        subprocess.run(["bash", str(REPO / "scripts/slurm/local-cluster.sh"), "start"], check=True)
        w = fresh(root, "slurm", a.tasks)
        env = dict(os.environ, REGIONINK=binary)
        cmd = ["sbatch", "--wait", "--array=0-1", "--time=60", f"--chdir={w}",
               str(REPO / "scripts/slurm/batch.sbatch"), "catalogue.jobs.ron"]
        row("Slurm array of 2 (local cluster), one cache", run([cmd], w, env), w)
    seconds = run([batch + ["--force"]], cached_dir)
    rows.append(("1 process, everything cached (--force)", seconds, a.tasks / seconds * 60, 0.0, 0))
    print(f"everything cached: {seconds:.2f} s, {seconds / a.tasks * 1e3:.0f} ms per task", flush=True)
    print("\n| run | wall clock | tasks per minute |\n|---|---|---|")
    for label, s, per_min, _, _ in rows:
        print(f"| {label} | {s:.1f} s | {per_min:.1f} |")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
