#!/usr/bin/env python3
"""`qbeamd commission` on emulated rigs it has never seen: for each rig a fresh emulated Uno
(qbeam-uno, the real StandardFirmata 2.4) whose plant is that rig, with a linkage ratio and a
servo level of its own; on half of them a bench rig's flaws (1.5 degrees of play, a 4 us servo
dead band, a rail bowed 3 % with its 16-point calibration, 4 ms wiper dropouts every 2 s).
The person's part, as a person runs it: `qbeamd calibrate --by-tilt --keep-linkage` (which asks
nothing: the rig finds its ends and direction, and keeps the default linkage, 1:1 with the level
at 90 degrees) on the rigs with a straight rail; on the bowed ones the 16-point table calibrate
records for them, with the same default linkage. The ball is then left at the 40 cm end stop and
the command runs with nobody touching the board. Prints one markdown row per rig (the linkage
the commissioning found against the rig's, the preset chosen, the identification's residual, the
learning's time, when the ball was first held, the whole command's time, the share of the hold
inside the goal state, or the step that failed and why) and the median time to a held ball.
Exits 1 when fewer than --need rigs ended commissioned.
  tests/bench/commission_rigs.py [--build build/release] [--seed 3] [--hold-s 60] [--rigs 1-8]
      [--calibrated]   the rig's own linkage in calibration.json, as a person's answer gives it
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

# Spread over the ranges: viscous 0.5-6 1/s, rolling 0-20 and breakaway 0-35 cm/s^2,
# servo 150-600 deg/s, lag 0-0.08 s. None is the default plant (4, 10, 28, 300, 0.05).
# A bench rig's non-idealities on half of them: play between horn and beam, a servo dead band, a
# bowed rail (with the 16-point calibration a person records for it) and wiper dropouts.
FLAWS = dict(backlash_deg=1.5, deadband_us=4, nonlinearity=0.03, dropout_every_s=2,
             dropout_s=0.004)
# Each rig's linkage (servo degrees per beam degree, the servo angle that levels the beam): a
# direct horn (1:1) to an L-shaped link's 4.5:1, the horn fitted within 3 degrees of 90. The
# rates and lags above are the beam's.
RIGS = [
    ("light, frictionless", dict(v=0.5, r=0, b=0, rate=600, lag=0.02, ratio=1, level=90), {}),
    ("light, quick servo", dict(v=1, r=5, b=10, rate=400, lag=0.04, ratio=4.5, level=93), FLAWS),
    ("slow servo", dict(v=2, r=6, b=18, rate=200, lag=0.07, ratio=2, level=88), {}),
    ("mid", dict(v=3, r=10, b=20, rate=300, lag=0.05, ratio=3, level=91), FLAWS),
    ("laggy, slowest servo", dict(v=4, r=15, b=25, rate=150, lag=0.08, ratio=1.5, level=92), {}),
    ("sticky", dict(v=5, r=14, b=35, rate=250, lag=0.06, ratio=2.5, level=87), FLAWS),
    ("stickiest, quick servo", dict(v=6, r=20, b=35, rate=500, lag=0.03, ratio=4, level=90), {}),
    ("no lag, slow servo", dict(v=1.5, r=2, b=5, rate=150, lag=0.0, ratio=3.5, level=89), FLAWS),
]


def plant_keys(p):
    return [f"plant.viscous_friction_per_s={p['v']}", f"plant.coulomb_friction_cm_s2={p['r']}",
            f"plant.breakaway_friction_cm_s2={p['b']}", f"plant.servo_rate_limit_deg_s={p['rate']}",
            f"plant.servo_time_constant_s={p['lag']}"]


def sixteen_points(nonlinearity):
    """What calibrate's 16 points record on a rail bowed by `nonlinearity` (the emulated Uno's
    bow: the reading is x + n*4x(1-x) of the span)."""
    points = []
    for k in range(16):
        x = k / 15
        points.append({"adc": round((x + nonlinearity * 4 * x * (1 - x)) * 1023),
                       "position_cm": 40 * x})
    return {"adc_points": points}


def the_rigs_servo(plant):
    return {"deg_per_beam_deg": plant["ratio"], "level_deg": plant["level"], "sign": 1,
            "pulse_min_us": 544, "pulse_max_us": 2400}


def calibrate(build, link, state, plant, flaws, args):
    """The person's part: the 16-point table on a bowed rail, else calibrate --by-tilt
    --keep-linkage; with --calibrated the rig's own linkage written in as a person's answer."""
    qbeamd = os.path.join(build, "daemon", "qbeamd")
    file = os.path.join(state, "calibration.json")
    if flaws.get("nonlinearity"):
        with open(file, "w") as f:
            json.dump(sixteen_points(flaws["nonlinearity"]), f)
    else:
        run = subprocess.run([qbeamd, "calibrate", "--serial", link, "--state-dir", state,
                              "--by-tilt", "--keep-linkage"], stdin=subprocess.DEVNULL,
                             capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError("calibrate failed: " + run.stdout[-500:] + run.stderr[-500:])
    if args.calibrated:
        with open(file) as f:
            calibration = json.load(f)
        calibration["servo"] = the_rigs_servo(plant)
        with open(file, "w") as f:
            json.dump(calibration, f)


def run_rig(build, firmware, index, name, plant, flaws, args):
    work = tempfile.mkdtemp(prefix=f"qbeam-commission-{index}-")
    link = os.path.join(work, "uno")
    state = os.path.join(work, "state")
    os.makedirs(state)
    flaw_args = [a for key, value in flaws.items()
                 for a in ("--" + key.replace("_", "-"), str(value))]
    uno = subprocess.Popen([os.path.join(build, "tests", "qbeam-uno"), "--firmware", firmware,
                            "--link", link, "--ball-cm", "40", "--linkage", str(plant["ratio"]),
                            "--level-deg", str(plant["level"]), *flaw_args,
                            "--set", *plant_keys(plant)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            if os.path.exists(link):
                break
            time.sleep(0.05)
        calibrate(build, link, state, plant, flaws, args)  # leaves the ball at an end stop
        start = time.monotonic()
        run = subprocess.run([os.path.join(build, "daemon", "qbeamd"), "commission", "--serial",
                              link, "--state-dir", state, "--seed", str(args.seed), "--hold-s",
                              str(args.hold_s)], capture_output=True, text=True)
        wall_s = time.monotonic() - start
    finally:
        uno.terminate()
        uno.wait()
    row = {"rig": f"{index}. {name}" + (" (flaws)" if flaws else ""), "plant": plant,
           "status": run.returncode, "wall_s": wall_s}
    with open(os.path.join(state, "calibration.json")) as f:
        servo = json.load(f).get("servo", {})
    row["ratio"] = servo.get("deg_per_beam_deg", 1.0)
    row["level"] = servo.get("level_deg", 90.0)
    # The last record's own estimate (not applied when within 5 % of the calibration's).
    try:
        with open(os.path.join(state, "identification", "identification.json")) as f:
            linkage = json.load(f)["linkage"]
        row["fitted_ratio"] = linkage["before"]["deg_per_beam_deg"] / linkage["command_gain"]
    except (OSError, KeyError):
        row["fitted_ratio"] = None
    if run.returncode == 0:
        with open(os.path.join(state, "commissioning", "serve.json")) as f:
            row["report"] = json.load(f)
    else:
        lines = [line for line in run.stderr.splitlines() if "commission: step" in line]
        row["why"] = lines[-1].split("error: ", 1)[-1] if lines else run.stderr[-300:]
    with open(os.path.join(work, "out.log"), "w") as f:
        f.write(run.stdout + run.stderr)
    row["log"] = os.path.join(work, "out.log")
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--build", default="build/release")
    parser.add_argument("--firmware", default="tests/uno/firmware/StandardFirmata-2.4-uno.hex")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--hold-s", type=float, default=60.0)
    parser.add_argument("--rigs", default=f"1-{len(RIGS)}")
    parser.add_argument("--need", type=int, default=7)
    parser.add_argument("--calibrated", action="store_true",
                        help="the rig's own linkage in calibration.json (a person's answer)")
    args = parser.parse_args()
    lo, _, hi = args.rigs.partition("-")
    chosen = range(int(lo), int(hi or lo) + 1)
    print("| rig | viscous 1/s, rolling, breakaway cm/s², servo °/s, lag s | linkage: rig's, "
          "found | level °: rig's, found | preset | id. residual cm | learning s | "
          "ball first held s | command s | hold inside | result |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    held = []
    rows = []
    errors = []
    for index in chosen:
        name, plant, flaws = RIGS[index - 1]
        row = run_rig(args.build, args.firmware, index, name, plant, flaws, args)
        rows.append(row)
        p = plant
        rig = f"{p['v']}, {p['r']}, {p['b']}, {p['rate']}, {p['lag']}"
        error = 100 * (row["ratio"] / p["ratio"] - 1)
        errors.append(abs(error))
        fitted = ("" if row["fitted_ratio"] is None else
                  f"; the last fit's {100 * (row['fitted_ratio'] / p['ratio'] - 1):+.1f} %")
        rig += (f" | {p['ratio']}, {row['ratio']:.2f} ({error:+.1f} %{fitted}) | "
                f"{p['level']}, {row['level']:.1f}")
        if row["status"] == 0:
            r = row["report"]
            held.append(r["held_after_s"])
            print(f"| {row['rig']} | {rig} | {r['preset']} | "
                  f"{r['identification']['validation_rms_cm']:.3f} | "
                  f"{r['learning']['wall_s']:.1f} | {r['held_after_s']:.0f} | {r['total_s']:.0f} | "
                  f"{100 * r['held_fraction']:.1f} % | held |", flush=True)
        else:
            print(f"| {row['rig']} | {rig} | | | | | | {row['wall_s']:.0f} | | "
                  f"{row['why']} |", flush=True)
    print()
    print(f"commissioned {len(held)} of {len(rows)}; median time to the held ball "
          f"{statistics.median(held):.0f} s" if held else f"commissioned 0 of {len(rows)}")
    print(f"linkage ratio found within {max(errors):.1f} % of the rig's (median "
          f"{statistics.median(errors):.1f} %); within 2 % on {sum(e <= 2 for e in errors)} of "
          f"{len(errors)}")
    for row in rows:
        print(f"log of {row['rig']}: {row['log']}")
    return 0 if len(held) >= min(args.need, len(rows)) else 1


if __name__ == "__main__":
    sys.exit(main())
