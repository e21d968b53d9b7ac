#!/usr/bin/env python3
"""How close `qbeamd calibrate --by-tilt` comes to a rail's ends, with nobody at the rig.

On the emulated Uno (the real StandardFirmata on simavr) behind each of commission_rigs.py's
eight rigs, the ball at the 40 cm end stop as a person leaves it, with a bench rig's flaws on
half of them: the command tilts the beam 20 servo degrees either way, reads the ball at rest on
each end stop and saves the ends and the servo's direction (--keep-linkage: it asks nothing).
The emulated rail reads 0 and 1023 at its ends (a bowed rail too: its bow is mid-rail), which is
what a person holding the ball there reads. Prints a table of the ends found, their error in
counts and in cm, the direction, and the command's time; exits 1 when an end is off by more than
--tolerance-counts or the direction is wrong.

  tests/bench/calibrate_by_tilt.py [--build build/release] [--rigs 1-8]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from commission_rigs import RIGS, plant_keys  # noqa: E402


def run_rig(build, firmware, plant, flaws):
    work = tempfile.mkdtemp(prefix="qbeam-tilt-")
    link = os.path.join(work, "uno")
    flaw_args = [a for key, value in flaws.items()
                 for a in ("--" + key.replace("_", "-"), str(value))]
    uno = subprocess.Popen([os.path.join(build, "tests", "qbeam-uno"), "--firmware", firmware,
                            "--link", link, "--ball-cm", "40", *flaw_args,
                            "--set", *plant_keys(plant)],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        uno.stdout.readline()  # its pseudo-terminal: the board is up
        start = time.monotonic()
        run = subprocess.run([os.path.join(build, "daemon", "qbeamd"), "calibrate", "--serial",
                              link, "--state-dir", os.path.join(work, "state"), "--by-tilt",
                              "--keep-linkage"], stdin=subprocess.DEVNULL, capture_output=True,
                             text=True, timeout=120)
        wall_s = time.monotonic() - start
    finally:
        uno.terminate()
        uno.wait()
    if run.returncode != 0:
        return {"status": run.returncode, "why": (run.stdout + run.stderr)[-300:], "wall_s": wall_s}
    with open(os.path.join(work, "state", "calibration.json")) as f:
        saved = json.load(f)
    points = saved["adc_points"]
    return {"status": 0, "near": points[0]["adc"], "far": points[1]["adc"],
            "sign": saved["servo"]["sign"], "wall_s": wall_s}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--build", default="build/release")
    parser.add_argument("--firmware", default="tests/uno/firmware/StandardFirmata-2.4-uno.hex")
    parser.add_argument("--rigs", default=f"1-{len(RIGS)}")
    parser.add_argument("--tolerance-counts", type=float, default=15.0)
    args = parser.parse_args()
    lo, _, hi = args.rigs.partition("-")
    print("| rig | 0 cm end (truth 0) | 40 cm end (truth 1023) | worst error | direction | "
          "command s |")
    print("|---|---|---|---|---|---|")
    worst = []
    good = True
    for index in range(int(lo), int(hi or lo) + 1):
        name, plant, flaws = RIGS[index - 1]
        row = run_rig(args.build, args.firmware, plant, flaws)
        rig = f"{index}. {name}" + (" (flaws)" if flaws else "")
        if row["status"] != 0:
            good = False
            print(f"| {rig} | | | | | {row['wall_s']:.1f} | failed: {row['why']!r}", flush=True)
            continue
        error = max(abs(row["near"] - 0.0), abs(row["far"] - 1023.0))
        worst.append(error)
        good = good and error <= args.tolerance_counts and row["sign"] == 1
        print(f"| {rig} | {row['near']:.1f} | {row['far']:.1f} | {error:.1f} counts "
              f"({error * 40.0 / 1023.0:.2f} cm) | {'right' if row['sign'] == 1 else 'WRONG'} | "
              f"{row['wall_s']:.1f} |", flush=True)
    if worst:
        print(f"\nworst end over {len(worst)} rigs: {max(worst):.1f} counts "
              f"({max(worst) * 40.0 / 1023.0:.2f} cm)")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
