#!/usr/bin/env python3
"""The tau bar of issue 22, through the preview page's own route: starts `regionink watch
--serve` on graphs/default.ron (the procedural scene, or MODEL), then sets `threshold.tau`
as the page does (`POST /api/set` with the page's token and origin) and times, per change, the
wall clock from the POST to the state showing the run finished with a new picture of `after`
(the kept lines and regions), and the watch's own report line (what recomputed, its seconds).

    python3 benches/tune_tau.py target/release/regionink [MODEL] [--edits N]

Every value is new (no cache hit); the optimization must stay cached. Figures: median, min, max.
"""

import json
import os
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from watch_edit import graph_text, parse_args, write_atomically  # noqa: E402

REPORT = re.compile(r"\[watch\] run (\d+): (\w+); recomputed \d+ node\(s\): \[([^\]]*)\];.*; ([0-9.]+) s$")


def main():
    binary, model, edits = parse_args(__doc__)
    folder = tempfile.mkdtemp(prefix="regionink-tune-bench-")
    graph = os.path.join(folder, "graph.ron")
    write_atomically(graph, graph_text(model))
    watch = subprocess.Popen(
        [binary, "watch", graph, "--allow-outside", "--serve", "--port", "0"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l.rstrip("\n")) for l in watch.stderr], daemon=True).start()

    def line_with(pattern, timeout=600):
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                line = lines.get(timeout=1)
            except queue.Empty:
                continue
            m = re.search(pattern, line) if isinstance(pattern, str) else pattern.search(line)
            if m:
                return m
        sys.exit(f"no line matching {pattern}")

    url = line_with(r"preview: (http://\S+)").group(1)
    line_with(r"\[watch\] run 1: ok")
    page = urllib.request.urlopen(url).read().decode()
    token = re.search(r'regionink-token" content="([0-9a-f]+)"', page).group(1)

    def state():
        return json.load(urllib.request.urlopen(url + "api/state"))

    def picture(s):
        return next(n for n in s["nodes"] if n["name"] == "after")["images"][0]["url"]

    walls, reports = [], []
    for i in range(edits):
        tau = 0.15 + 0.8 * (i + 0.5) / edits
        before = state()
        body = json.dumps({"node": "threshold", "param": "tau", "value": f"{tau:.4f}"}).encode()
        headers = {"Content-Type": "application/json", "X-Regionink-Token": token, "Origin": url.rstrip("/")}
        t0 = time.perf_counter()
        urllib.request.urlopen(urllib.request.Request(url + "api/set", data=body, headers=headers)).read()
        while True:
            s = state()
            if s["run"] > before["run"] and s["phase"] == "ok":
                break
            time.sleep(0.002)
        wall = time.perf_counter() - t0
        m = line_with(REPORT)
        recomputed = m.group(3)
        assert "optimize" not in recomputed, recomputed
        walls.append(wall)
        reports.append(float(m.group(4)))
        changed = "new picture" if picture(s) != picture(before) else "same picture"
        print(f"tau {tau:.4f}: POST to state {wall * 1000:.0f} ms ({changed}); report {m.group(4)} s; recomputed [{recomputed}]")
    watch.kill()
    for name, xs in [("POST to state", walls), ("report line", reports)]:
        print(f"{name}: median {statistics.median(xs) * 1000:.0f} ms, min {min(xs) * 1000:.0f}, max {max(xs) * 1000:.0f}")


if __name__ == "__main__":
    main()
