#!/usr/bin/env python3
"""The external agent's figures (docs/AGENTS.md), on the real daemon and the simulated plant:

1. Lock-step: agent steps per second from Python (QbeamEnv, a PD agent), against the goal of
   5 000, and beside it the same loop of Python work with no daemon behind it (the agent's own
   share of the time).
2. Real time at 20 ms: the share of periods of a PD agent's episode without a fresh action
   (goal: at most 0.1 %), late actions, and the loop's wake-up latency A-B-A: a daemon without
   an agent, one with the agent connected, one without again, each --seconds long, in the same
   run (fresh daemons, so each histogram is its phase's alone).

    tests/bench/agent_bench.py [--build build/release] [--steps 30000] [--seconds 60]
"""
import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))
sys.path.insert(0, str(ROOT / "tests" / "support"))
from qbeam import QbeamEnv  # noqa: E402
from qbeam_daemon import Daemon as SharedDaemon  # noqa: E402
from qbeam_http import call  # noqa: E402


def Daemon(qbeamd, *sets):
    """The shared daemon (tests/support/qbeam_daemon.py), at serve's own priority."""
    return SharedDaemon(qbeamd, *sets, prefix="qbeam-agent-bench-")


def pd(obs):
    x, v, _ = obs
    return [max(-0.3, min(0.3, 1.2 * (0.2 - x) - 0.9 * v))]


def lockstep(qbeamd, steps):
    daemon = Daemon(qbeamd)
    try:
        env = QbeamEnv(daemon.socket, clock="lockstep", settle_ends=False)
        obs, _ = env.reset(seed=1)
        start = time.perf_counter()
        for _ in range(steps):
            obs, _, terminated, truncated, _ = env.step(pd(obs))
            if terminated or truncated:
                obs, _ = env.reset()
        wall = time.perf_counter() - start
        env.close()
    finally:
        daemon.stop()
    # The agent's own work alone: the same PD and numpy arrays, no socket.
    import numpy as np
    obs = np.array([0.1, 0.0, 0.0])
    start = time.perf_counter()
    for _ in range(steps):
        a = pd(obs)
        obs = np.array([obs[0] + 1e-6 * a[0], obs[1], a[0]])
    alone = time.perf_counter() - start
    return steps / wall, steps / alone


def wakeup(daemon):
    return call(daemon.base, "GET", "/api/v1/status")["loop"]["wakeup_latency_us"]


def realtime(qbeamd, seconds):
    rows = []
    for phase in ("A: no agent", "B: agent", "A: no agent"):
        daemon = Daemon(qbeamd, "learn.period_s=0.02")
        try:
            figures = {}
            if phase.startswith("B"):
                env = QbeamEnv(daemon.socket, clock="realtime", settle_ends=False,
                               max_iterations=10 ** 7)
                obs, info = env.reset(seed=2, options={"start_m": 0.1})
                first = info["period"]
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    obs, _, terminated, truncated, info = env.step(pd(obs))
                    if terminated or truncated:
                        raise SystemExit(f"the episode ended: {info['end']}")
                periods = info["period"] - first
                figures = {"periods": periods, "misses": info["misses"], "late": info["late"]}
                env.close()
            else:
                call(daemon.base, "PUT", "/api/v1/mode", {"mode": "lqr"})
                time.sleep(seconds)
            figures["wakeup"] = wakeup(daemon)
            rows.append((phase, figures))
        finally:
            daemon.stop()
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=str(ROOT / "build" / "release"))
    parser.add_argument("--steps", type=int, default=30000)
    parser.add_argument("--seconds", type=float, default=60)
    args = parser.parse_args()
    qbeamd = os.path.join(args.build, "daemon", "qbeamd")
    rate, alone = lockstep(qbeamd, args.steps)
    print("| lock-step | measured | goal |\n|---|---|---|")
    print(f"| agent steps per second (PD agent in Python, {args.steps} steps) | {rate:.0f} "
          f"({rate / 5000:.1f}x the goal) | >= 5000 |")
    print(f"| the same agent's work with no daemon behind it | {alone:.0f} per second | |")
    print()
    rows = realtime(qbeamd, args.seconds)
    print(f"| real time, 20 ms, {args.seconds:.0f} s each | periods | without a fresh action | "
          "late | wake-up p50 / p99 / p99.9 / max us |\n|---|---|---|---|---|")
    for phase, f in rows:
        w = f["wakeup"]
        lat = f"{w['p50']:.0f} / {w['p99']:.0f} / {w['p999']:.0f} / {w['max']:.0f}"
        if "periods" in f:
            share = 100.0 * f["misses"] / max(1, f["periods"])
            print(f"| {phase} | {f['periods']} | {f['misses']} ({share:.3f} %; goal <= 0.1 %) | "
                  f"{f['late']} | {lat} |")
        else:
            print(f"| {phase} | {w['samples']} | | | {lat} |")


if __name__ == "__main__":
    main()
