#!/usr/bin/env python3
"""The quick start's promise, measured on the real daemon: for each session seed, a fresh qbeamd
on the simulated plant learns the paper's 20 trials (with --until gate: rounds of them until a
learned controller passes, learn.until=gate), its gate picks the network or the fallback, and
the ball is then held in the goal state by whichever drives (the last 60 s of plant time). Prints one line per seed and the
count, with the rounds, trials and plant time learning took; exits 1 if any seed ends with the
ball not held.
  tests/bench/gate_seeds.py [--qbeamd build/release/daemon/qbeamd] [--seeds 1-20] [--speed 200]
                            [--until trials|gate]
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
from qbeam_http import call as _call, free_port  # noqa: E402


def call(base, method, path, body=None):
    return _call(base, method, path, body, timeout=10)


HELD_S = 60.0  # plant time the ball must stay in the goal state at the end


def until(what, predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(what)


def one_seed(qbeamd, seed, speed, learn_until="trials"):
    port = free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    with tempfile.TemporaryDirectory() as state:
        daemon = subprocess.Popen([qbeamd, "serve", "--sim-speed", str(speed), "--http",
                                   f"127.0.0.1:{port}", "--state-dir", state, "--set",
                                   "serve.start_mode=idle", "--set", f"learn.until={learn_until}"],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            until("the API", lambda: _up(base), 10)
            started = time.monotonic()
            call(base, "POST", "/trials", {"seed": seed})
            status = until("the session's end", lambda: _completed(base), 1200)
            learning_wall_s = time.monotonic() - started
            gate = status["learning"]["gate"]
            session = status["learning"]["session"]
            period_s = call(base, "GET", "/config")["values"]["learn.period_s"]
            iterations, offset = 0, 0
            while True:  # the trials' list in pages of 1000
                page = call(base, "GET", f"/trials?offset={offset}&limit=1000")
                iterations += sum(t["iterations"] for t in page["trials"])
                offset += len(page["trials"])
                if not page["trials"] or offset >= page["total"]:
                    break
            plant_s = iterations * period_s
            learning = {"rounds": session.get("round", 1),
                        "trials": session.get("rounds_trials", 0) + session["trials"],
                        "plant_s": plant_s, "wall_s": learning_wall_s}
            # 130 s of plant time in the chosen mode (the ball is where learning left it: the
            # gate allows a controller 120 periods, 38 s, to settle), then the last 60 s.
            time.sleep(130.0 / speed)
            newest = call(base, "GET", "/telemetry?limit=1")["newest"]
            samples = call(base, "GET", f"/telemetry?since={max(newest - 250, 0)}&limit=250")["samples"]
            tail = [s for s in samples if s["t_s"] >= samples[-1]["t_s"] - HELD_S]
            held = bool(tail) and all(16.0 <= s["position_cm"] < 24.0 for s in tail) and \
                all(s["mode"] == gate["chosen"] for s in tail)
            return (gate, held, min(s["position_cm"] for s in tail),
                    max(s["position_cm"] for s in tail), learning)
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
    going_on = session and (session.get("outcome") or "").startswith("round ")
    if session and session["state"] == "completed" and not going_on and gate and \
            s["mode"] == gate["chosen"]:
        return s
    return None


def seed_arguments(seeds, speed, extra=None):
    """The session benches' command line: --qbeamd, --seeds A-B, --speed; (args, seed range).
    `extra(parser)` adds a bench's own options."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--qbeamd", default="build/release/daemon/qbeamd")
    parser.add_argument("--seeds", default=seeds)
    parser.add_argument("--speed", type=float, default=speed)
    if extra:
        extra(parser)
    args = parser.parse_args()
    lo, _, hi = args.seeds.partition("-")
    return args, range(int(lo), int(hi or lo) + 1)


def main():
    args, seeds = seed_arguments(
        "1-20", 200, lambda p: p.add_argument("--until", choices=["trials", "gate"], default="trials"))
    held_count = 0
    learned = 0
    by = {}
    rounds, trials, plant = [], [], []
    for seed in seeds:
        gate, held, lo_cm, hi_cm, learning = one_seed(args.qbeamd, seed, args.speed, args.until)
        held_count += held
        learned += gate["chosen"] in ("tabular", "network")
        by[gate["chosen"]] = by.get(gate["chosen"], 0) + 1
        rounds.append(learning["rounds"])
        trials.append(learning["trials"])
        plant.append(learning["plant_s"])
        tests = ", ".join(f"{t['controller']} {'passed' if t['passed'] else 'failed'} "
                          f"{t['settled']}/{t['starts']}" for t in gate["tests"])
        print(f"seed {seed:3d}: {tests}; {gate['chosen']} drives after {learning['rounds']} "
              f"round(s), {learning['trials']} trials, {learning['plant_s']:.0f} s of plant time "
              f"({learning['wall_s']:.1f} s at sim speed {args.speed:g}); last {HELD_S:g} s in "
              f"[{lo_cm:.1f}, {hi_cm:.1f}] cm: {'held' if held else 'NOT HELD'}", flush=True)

    def spread(values):
        v = sorted(values)
        mid = v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])
        return f"{mid:g} [{v[0]:g}, {v[-1]:g}]"
    print(f"held on {held_count} of {len(seeds)} seeds; a learned controller drives on {learned}; "
          f"driven by " + ", ".join(f"{k} on {v}" for k, v in sorted(by.items())))
    print(f"rounds {spread(rounds)}, trials {spread(trials)}, learning plant time s "
          f"{spread([round(p) for p in plant])} (median [min, max])")
    return 0 if held_count == len(seeds) else 1


if __name__ == "__main__":
    sys.exit(main())
