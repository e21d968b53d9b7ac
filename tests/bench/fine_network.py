#!/usr/bin/env python3
"""The fine preset's network against its target, on the seeds it was developed on and on
held-out ones, through qbeamd experiment itself: from 15 cm into +/-1 cm of 20 cm in under 2 s,
overshoot under 5 %, steady-state error under 0.3 cm, no end stop; and its ITAE beside the
LQR's on the same seed. Judged on the simulated ball's true position (--band ball: a noise peak
of the readings is no overshoot) and, for comparison, on the readings. Prints one markdown table.
  tests/bench/fine_network.py [--qbeamd build/release/daemon/qbeamd] [--seeds 1-16 17-116]
                              [--set key=value ...]
"""
import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

START_CM = "15"


def meets(row):
    return (row["settled"] == "1" and float(row["settling_time_s"]) < 2.0
            and float(row["overshoot_pct"]) < 5.0
            and abs(float(row["settled_position_cm"]) - 20.0) < 0.3
            and row["reached_end_stop"] == "0")


def sweep(qbeamd, seeds, sets, out):
    command = [qbeamd, "experiment", "--preset", "fine", "--seeds", seeds, "--band", "ball",
               "--out", str(out)]
    for s in sets:
        command += ["--set", s]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = {}
    with open(out / "runs.csv") as f:
        lines = [line for line in f if not line.startswith("#")]
    for r in csv.DictReader(lines):
        if r["start_cm"] == START_CM:
            rows[(int(r["seed"]), r["controller"], r["band"])] = r
    return rows


def figures(rows, controller):
    seeds = sorted({k[0] for k in rows})
    out = {"seeds": len(seeds)}
    for band in ("ball", "tight"):
        out["met_" + band] = sum(meets(rows[(s, controller, band)]) for s in seeds)
        ratios = [float(rows[(s, controller, band)]["itae"]) / float(rows[(s, "lqr", band)]["itae"])
                  for s in seeds]
        out["itae_" + band] = statistics.median(ratios)
    misses = [s for s in seeds if not meets(rows[(s, controller, "ball")])]
    out["misses"] = ", ".join(
        "%d (%.1f %%, %.2f cm, %s s)" % (s, float(rows[(s, controller, "ball")]["overshoot_pct"]),
                                         float(rows[(s, controller, "ball")]["settled_position_cm"]),
                                         rows[(s, controller, "ball")]["settling_time_s"])
        for s in misses) or "none"
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--qbeamd", default="build/release/daemon/qbeamd")
    parser.add_argument("--seeds", nargs="+", default=["1-16", "17-116"])
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    print("| seeds | controller | target met, ball | target met, readings | "
          "ITAE / LQR's (median), ball | ITAE / LQR's (median), readings | missed (overshoot, "
          "settled at, settling time) |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for k, seeds in enumerate(args.seeds):
            rows = sweep(args.qbeamd, seeds, args.set, Path(tmp) / str(k))
            for controller in ("network", "tabular", "pid", "lqr"):
                f = figures(rows, controller)
                print("| %s | %s | %d/%d | %d/%d | %.2f | %.2f | %s |" % (
                    seeds, controller, f["met_ball"], f["seeds"], f["met_tight"], f["seeds"],
                    f["itae_ball"], f["itae_tight"],
                    f["misses"] if controller == "network" else "-"))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
