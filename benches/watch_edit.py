#!/usr/bin/env python3
"""Watch-mode edit latency (issue 17): drives `regionink watch`, edits the graph, and times each
re-run by the watch's own report line (`[watch] run N: ...; S s`) and by the wall clock from the
edit to that line, checking the new picture is on disk.

    python3 benches/watch_edit.py target/release/regionink [MODEL] [--edits N]

The graph is graphs/default.ron in a temporary folder, its scene the procedural one or MODEL
(any file `load_mesh` reads). Two kinds of edit, N of each, every value new (so no cache hit):
the prefilter's alpha (the map, the optimization and everything after it re-run) and a stroke
width of `stylize` (stylize and composite re-run). Figures: the median, minimum and maximum.
"""

import os
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPORT = re.compile(r"\[watch\] run (\d+): (\w+);.*; ([0-9.]+) s$")


def graph_text(model):
    with open(os.path.join(HERE, "..", "graphs", "default.ron")) as f:
        text = f.read()
    if model:
        text = text.replace(
            '"scene": (stage: "procedural", params: (seed: 1)),',
            '"scene": (stage: "load_mesh", params: (path: "%s")),' % os.path.abspath(model),
        )
    return text.replace("out/default/", "out/")


def write_atomically(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def parse_args(usage):
    """BINARY [MODEL] [--edits N] from the command line: the binary's absolute path, the model
    (None: the procedural scene) and N (default 5); `usage` printed and exit without a binary."""
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    edits = 5
    if "--edits" in sys.argv:
        edits = int(sys.argv[sys.argv.index("--edits") + 1])
        args = [a for a in args if a != str(edits)]
    if not args:
        sys.exit(usage)
    return os.path.abspath(args[0]), (args[1] if len(args) > 1 else None), edits


def main():
    binary, model, edits = parse_args(__doc__)
    folder = tempfile.mkdtemp(prefix="regionink-watch-bench-")
    graph = os.path.join(folder, "graph.ron")
    text = graph_text(model)
    write_atomically(graph, text)
    watch = subprocess.Popen(
        [binary, "watch", graph, "--allow-outside"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, cwd=folder,
    )
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l.rstrip("\n")) for l in watch.stderr], daemon=True).start()

    def next_report(timeout=600):
        deadline = time.monotonic() + timeout
        while True:
            line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            m = REPORT.search(line)
            if m:
                return time.monotonic(), m.group(2), float(m.group(3)), line

    try:
        _, outcome, seconds, line = next_report()
        print(f"first run: {outcome}, {seconds:.3f} s")
        styled = os.path.join(folder, "out", "styled.png")
        results = {}
        for kind in ("alpha", "stylize"):
            reported, wall = [], []
            for i in range(edits):
                if kind == "alpha":
                    new = text.replace("params: (alpha: 35.0, seed: 0)", f"params: (alpha: {36.0 + i}, seed: 0)")
                else:
                    new = text.replace("Width(2.5)", f"Width({2.6 + 0.1 * i:.1f})")
                assert new != text, f"the {kind} edit found nothing to change"
                before = os.stat(styled).st_mtime_ns
                start = time.monotonic()
                write_atomically(graph, new)
                end, outcome, seconds, line = next_report()
                if outcome != "ok" or os.stat(styled).st_mtime_ns == before:
                    sys.exit(f"the {kind} edit did not give a new picture: {line}")
                reported.append(seconds)
                wall.append(end - start)
                print(f"  {kind} edit {i + 1}: {line.split('; ', 1)[1]} (wall {end - start:.3f} s)")
            results[kind] = (reported, wall)
        for kind, (reported, wall) in results.items():
            print(
                f"{kind} edit, new drawing on disk: watch's report {statistics.median(reported):.3f} s median "
                f"({min(reported):.3f}-{max(reported):.3f}); edit to report line {statistics.median(wall):.3f} s"
            )
    finally:
        watch.terminate()
        watch.wait(timeout=10)


if __name__ == "__main__":
    main()
