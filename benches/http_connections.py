#!/usr/bin/env python3
"""Whether the preview answers every connection while others are kept alive, on a loaded machine.

Starts `regionink watch --serve --port 0` on a two-node graph in a temporary folder, loads every
core with busy loops (--load N processes), then for --rounds rounds opens --connections
connections at once, sends one GET on each, keeps them all open, and counts the ones that got no
answer within 3 s. A browser opens several connections at once and keeps them alive; tiny_http
0.12's connection pool could leave one of them queued until another closed (a preview picture
that never loaded, seen in CI).

    cargo build --release && python3 benches/http_connections.py target/release/regionink
        [--connections 8] [--rounds 6] [--load 6]
"""

import argparse
import multiprocessing
import socket
import subprocess
import tempfile
import time
from pathlib import Path

GRAPH = """(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (width: 240, height: 135)),
    },
)
"""


def busy(seconds):
    end = time.time() + seconds
    while time.time() < end:
        pass


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary")
    ap.add_argument("--connections", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--load", type=int, default=6, help="busy processes while probing")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        graph = Path(tmp) / "g.ron"
        graph.write_text(GRAPH)
        watch = subprocess.Popen(
            [args.binary, "watch", str(graph), "--serve", "--port", "0"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            port = None
            for line in watch.stdout:
                if "preview: http://" in line:
                    port = int(line.strip().rsplit(":", 1)[1].rstrip("/"))
                if "run 1:" in line:
                    break
            assert port, "the watch printed no preview address"
            load = [multiprocessing.Process(target=busy, args=(60,)) for _ in range(args.load)]
            for p in load:
                p.start()
            held, stuck = [], 0
            try:
                for r in range(args.rounds):
                    socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(args.connections)]
                    for s in socks:
                        s.sendall(f"GET /favicon.svg HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
                    for i, s in enumerate(socks):
                        s.settimeout(3)
                        try:
                            if not s.recv(100):
                                stuck += 1
                                print(f"round {r}: connection {i} closed without an answer")
                        except socket.timeout:
                            stuck += 1
                            print(f"round {r}: connection {i} got no answer in 3 s")
                    held += socks
            finally:
                for p in load:
                    p.terminate()
            print(f"{stuck} of {args.connections * args.rounds} connections got no answer")
        finally:
            watch.terminate()
            watch.wait()


if __name__ == "__main__":
    main()
