#!/usr/bin/env python3
"""The fine preset's network as the daemon has it, measured on the real daemon: for each session
seed a fresh `qbeamd serve --preset fine` on the simulated plant learns its session (800 trials,
the network fitted, widened to the observer's three inputs and refined), then
- POST /evaluate from 15 cm, the network's run judged on the simulated ball against the fine
  target (into +/-1 cm of 20 cm in under 2 s, overshoot under 5 %, steady-state error under
  0.3 cm, no end stop);
- the loop drives the network (PUT /mode network) for 60 s of plant time, and the last 10 s of
  telemetry must stay within +/-1 cm of 20 cm.
Prints one line per seed and the counts; exits 1 if any seed's loop did not hold the ball.
  tests/bench/daemon_fine_network.py [--qbeamd build/release/daemon/qbeamd] [--seeds 1-10]
                                     [--speed 400]
"""
import subprocess
import sys
import tempfile
import time

from gate_seeds import _up, call, free_port, seed_arguments, until


def meets(run):
    m = run["ball_band"]
    return (m["settled"] and m["settling_time_s"] < 2.0 and m["overshoot_pct"] < 5.0
            and abs(m["steady_state_error_cm"]) < 0.3 and not run["reached_end_stop"])


def _completed(base):
    s = call(base, "GET", "/status")
    session = s["learning"]["session"]
    if session and session["state"] == "completed" and s["controllers"]["network"]:
        return s
    return None


def one_seed(qbeamd, seed, speed):
    port = free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    with tempfile.TemporaryDirectory() as state:
        daemon = subprocess.Popen([qbeamd, "serve", "--preset", "fine", "--sim-speed", str(speed),
                                   "--http", f"127.0.0.1:{port}", "--state-dir", state, "--set",
                                   "serve.start_mode=idle"],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            until("the API", lambda: _up(base), 10)
            call(base, "POST", "/trials", {"seed": seed})
            until("the session's end", lambda: _completed(base), 600)
            network = call(base, "GET", "/network")
            runs = {r["name"]: r for r in call(base, "POST", "/evaluate", {"start_cm": 15})["controllers"]}
            run = runs["network"]
            call(base, "PUT", "/mode", {"mode": "network", "accept_failed_gate": True})
            time.sleep(60.0 / speed)
            newest = call(base, "GET", "/telemetry?limit=1")["newest"]
            samples = call(base, "GET", f"/telemetry?since={max(newest - 150, 0)}&limit=150")["samples"]
            tail = [s for s in samples if s["t_s"] >= samples[-1]["t_s"] - 10.0]
            held = bool(tail) and all(abs(s["position_cm"] - 20.0) <= 1.0 for s in tail) and \
                all(s["mode"] == "network" for s in tail)
            span = (min(s["position_cm"] for s in tail), max(s["position_cm"] for s in tail))
            return network["inputs"], run, held, span
        finally:
            daemon.terminate()
            daemon.wait(timeout=10)


def main():
    args, seeds = seed_arguments("1-10", 400)
    met_count = held_count = 0
    for seed in seeds:
        inputs, run, held, (lo_cm, hi_cm) = one_seed(args.qbeamd, seed, args.speed)
        ok = meets(run)
        met_count += ok
        held_count += held
        m = run["ball_band"]
        settling = "-" if m["settling_time_s"] is None else f"{m['settling_time_s']:.1f}"
        print(f"seed {seed:3d}: inputs {','.join(inputs)}; evaluate: settled {m['settled']} in "
              f"{settling} s, overshoot {m['overshoot_pct']:.1f} %, at "
              f"{m['settled_position_cm']:.2f} cm: {'met' if ok else 'MISSED'}; loop, last 10 s "
              f"in [{lo_cm:.2f}, {hi_cm:.2f}] cm: {'held' if held else 'NOT HELD'}", flush=True)
    print(f"target met on {met_count} of {len(seeds)} session seeds; held by the loop on "
          f"{held_count} of {len(seeds)}")
    return 0 if held_count == len(seeds) else 1


if __name__ == "__main__":
    sys.exit(main())
