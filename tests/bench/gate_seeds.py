#!/usr/bin/env python3
"""The quick start's promise, measured on the real daemon: for each session seed, a fresh qbeamd
on the simulated plant learns the paper's 20 trials, its gate picks the network or the fallback,
and the ball is then held in the goal state by whichever drives. Prints one line per seed and
the count; exits 1 if any seed ends with the ball not held.
  tests/bench/gate_seeds.py [--qbeamd build/release/daemon/qbeamd] [--seeds 1-20] [--speed 200]
"""
import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(base, method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method,
                                 headers={"Content-Type": "application/json"} if data else {})
    with urllib.request.urlopen(req, timeout=10) as res:
        return json.loads(res.read() or b"null")


def until(what, predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(what)


def one_seed(qbeamd, seed, speed):
    port = free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    with tempfile.TemporaryDirectory() as state:
        daemon = subprocess.Popen([qbeamd, "serve", "--sim-speed", str(speed), "--http",
                                   f"127.0.0.1:{port}", "--state-dir", state, "--set",
                                   "serve.start_mode=idle"],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            until("the API", lambda: _up(base), 10)
            call(base, "POST", "/trials", {"seed": seed})
            status = until("the session's end", lambda: _completed(base), 120)
            gate = status["learning"]["gate"]
            # 60 s of plant time in the chosen mode, then the last 10 s of telemetry.
            time.sleep(60.0 / speed)
            newest = call(base, "GET", "/telemetry?limit=1")["newest"]
            samples = call(base, "GET", f"/telemetry?since={max(newest - 40, 0)}&limit=40")["samples"]
            tail = [s for s in samples if s["t_s"] >= samples[-1]["t_s"] - 10.0]
            held = bool(tail) and all(16.0 <= s["position_cm"] < 24.0 for s in tail) and \
                all(s["mode"] == gate["chosen"] for s in tail)
            return gate, held, min(s["position_cm"] for s in tail), max(s["position_cm"] for s in tail)
        finally:
            daemon.terminate()
            daemon.wait(timeout=10)


def _up(base):
    try:
        return call(base, "GET", "/status")
    except OSError:
        return None


def _completed(base):
    s = call(base, "GET", "/status")
    session = s["learning"]["session"]
    gate = s["learning"]["gate"]
    if session and session["state"] == "completed" and gate and s["mode"] == gate["chosen"]:
        return s
    return None


def seed_arguments(seeds, speed):
    """The session benches' command line: --qbeamd, --seeds A-B, --speed; (args, seed range)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--qbeamd", default="build/release/daemon/qbeamd")
    parser.add_argument("--seeds", default=seeds)
    parser.add_argument("--speed", type=float, default=speed)
    args = parser.parse_args()
    lo, _, hi = args.seeds.partition("-")
    return args, range(int(lo), int(hi or lo) + 1)


def main():
    args, seeds = seed_arguments("1-20", 200)
    held_count = 0
    by = {}
    for seed in seeds:
        gate, held, lo_cm, hi_cm = one_seed(args.qbeamd, seed, args.speed)
        held_count += held
        by[gate["chosen"]] = by.get(gate["chosen"], 0) + 1
        tests = ", ".join(f"{t['controller']} {'passed' if t['passed'] else 'failed'} "
                          f"{t['settled']}/{t['starts']}" for t in gate["tests"])
        print(f"seed {seed:3d}: {tests}; {gate['chosen']} drives; last 10 s in "
              f"[{lo_cm:.1f}, {hi_cm:.1f}] cm: {'held' if held else 'NOT HELD'}", flush=True)
    print(f"held on {held_count} of {len(seeds)} seeds; driven by " +
          ", ".join(f"{k} on {v}" for k, v in sorted(by.items())))
    return 0 if held_count == len(seeds) else 1


if __name__ == "__main__":
    sys.exit(main())
