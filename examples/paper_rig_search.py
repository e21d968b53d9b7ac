#!/usr/bin/env python3
"""The search that chose the paper-rig preset (docs/MODEL.md, "The paper's rig, reconstructed").

Each point of the family is a set of `--set` keys for `qbeamd experiment --seeds 1-20 --json`
(calibration seeds only: the held-out seeds 21-220 are never run here). Its loss is the sum of
squared misses of every figure of the paper's Table 3 and section 6, each in units of its goal's
tolerance (docs/MODEL.md), plus hinges on the three seed-by-seed comparisons and on how often
the controllers settle at all (a median over two settled seeds is no figure). Stage 1 draws
points uniformly at random over the family; stage 2 perturbs the best ones. With 20 seeds a
median over the settled ones is noisy, and the single best point is partly a lucky draw: stage 3
("neighbour") runs 8 neighbours of each of the 20 best points (each key moved by a normal step
of 5 % of its range, the method choices kept), and the point chosen is the one whose own loss
and its neighbours' have the smallest mean. Stage 4 ("flip") runs the chosen point with each
open method choice read each other way, one at a time. Every point tried is a row of the CSV,
written as it is tried; --resume takes the rows an interrupted search wrote (the draws are
seeded, so the same points come again) and runs only the rest.

  examples/paper_rig_search.py [--qbeamd build/release/daemon/qbeamd] [--seeds 1-20]
                               [--points 600] [--refine 300] [--seed 1]
                               [--out paper_rig_search.csv]
                               [--resume] [--show CSV] [--median-seed RUNS.csv]
"""
import argparse
import csv
import json
import math
import random
import subprocess
import sys

# The family: continuous keys with their ranges, then the open method choices.
CONTINUOUS = {
    "plant.command_delay_s": (0.0, 0.3),
    "plant.servo_time_constant_s": (0.02, 1.0),
    "plant.servo_rate_limit_deg_s": (10.0, 300.0),
    "plant.viscous_friction_per_s": (0.5, 8.0),
    "plant.coulomb_friction_cm_s2": (0.0, 30.0),
    "breakaway_extra_cm_s2": (0.0, 30.0),  # breakaway = coulomb + this
    "sensor.noise_cm": (0.05, 1.5),
}
CHOICES = {
    "learn.action_grid": ["endpoints", "centres", "with_zero"],
    "net.samples_per_state": ["1", "8"],
    "learn.settle_iterations": ["10", "20"],
    "net.hidden_units": ["3", "10"],
}
KEYS = list(CONTINUOUS) + list(CHOICES)

# The paper's figures and the tolerances of the goal (docs/MODEL.md).
TARGETS = {
    "trials_settled": (14.0, 2.0),
    "tabular_iteration": (32.0, 8.0),
    "network_iteration": (35.0, 8.0),
    "tabular_position_cm": (18.0, 1.5),
    "network_position_cm": (21.0, 1.5),
}
SHARE_TARGET = 0.55  # "more than half", with a margin
SHARE_SCALE = 0.1
NEIGHBOURHOOD_POINTS = 20
NEIGHBOURS = 8
SETTLED_TARGET = 0.5  # each learned controller settles from 5 cm on at least half of the seeds
FIGURES = list(TARGETS) + ["tabular_settled", "network_settled", "network_later",
                           "network_closer", "network_smaller", "both_settled"]


def set_args(point):
    args = []
    for key, value in point.items():
        if key == "breakaway_extra_cm_s2":
            total = float(point["plant.coulomb_friction_cm_s2"]) + float(value)
            args += ["--set", f"plant.breakaway_friction_cm_s2={total:.4g}"]
        else:
            text = f"{value:.4g}" if isinstance(value, float) else value
            args += ["--set", f"{key}={text}"]
    return args


def figures(qbeamd, seeds, point):
    out = subprocess.run([qbeamd, "experiment", "--seeds", seeds, "--json"] + set_args(point),
                         capture_output=True, text=True, check=True)
    result = json.loads(out.stdout)
    by_name = {c["controller"]: c for c in result["controllers"]}
    tab, net = by_name["tabular"], by_name["network"]
    vs = result["network_vs_tabular"]
    both = vs["both_settled"]
    return {
        "trials_settled": result["learning_trials_settled"]["median"],
        "tabular_iteration": tab["settle_iterations"].get("median"),
        "network_iteration": net["settle_iterations"].get("median"),
        "tabular_position_cm": tab["settled_position_cm"]["median"],
        "network_position_cm": net["settled_position_cm"]["median"],
        "tabular_settled": tab["settled"] / tab["runs"],
        "network_settled": net["settled"] / net["runs"],
        "network_later": vs["settles_later"] / both if both else 0.0,
        "network_closer": vs["closer_to_setpoint"] / result["seeds"],
        "network_smaller": vs["smaller_oscillation"] / both if both else 0.0,
        "both_settled": both,
    }


def loss(fig):
    total = 0.0
    for name, (target, tolerance) in TARGETS.items():
        value = fig[name]
        if value is None:  # nothing settled: as far off as a whole run
            value = 120.0
        total += ((value - target) / tolerance) ** 2
    for name in ("network_later", "network_closer", "network_smaller"):
        total += (max(0.0, SHARE_TARGET - fig[name]) / SHARE_SCALE) ** 2
    for name in ("tabular_settled", "network_settled"):
        total += (max(0.0, SETTLED_TARGET - fig[name]) / SHARE_SCALE) ** 2
    return total


def short(figure):
    """A figure as the CSV holds it: 4 significant digits, empty when nothing settled."""
    return "" if figure in (None, "") else f"{float(figure):.4g}"


def rounded(value):
    return float(f"{value:.4g}")  # the value the command line gets


def draw(rng):
    point = {k: rounded(rng.uniform(lo, hi)) for k, (lo, hi) in CONTINUOUS.items()}
    point.update({k: rng.choice(v) for k, v in CHOICES.items()})
    return point


def perturb(rng, point, step=0.1, flip_chance=0.15):
    new = dict(point)
    for key, (lo, hi) in CONTINUOUS.items():
        span = hi - lo
        new[key] = rounded(min(hi, max(lo, point[key] + rng.gauss(0.0, step * span))))
    for key, values in CHOICES.items():
        if rng.random() < flip_chance:
            new[key] = rng.choice(values)
    return new


def show(path, top):
    rows = list(csv.DictReader(open(path)))
    rows.sort(key=lambda r: float(r["loss"]))
    for row in rows[:top]:
        print(" ".join(f"{k}={row[k]}" for k in ["loss"] + KEYS + FIGURES))
    print(f"{len(rows)} points")
    for key, values in CHOICES.items():
        for value in values:
            best = min((float(r["loss"]) for r in rows if r[key] == value), default=math.inf)
            print(f"best loss with {key}={value}: {best:.2f}")


def median_seed(path):
    """The seed of a sweep's runs.csv (goal band, from 5 cm) whose four Table 3 figures are
    nearest the sweep's medians, in the goal's tolerances, of those where both controllers
    settled: the seed whose figures are drawn."""
    rows = [r for r in csv.DictReader(line for line in open(path) if not line.startswith("#"))
            if r["band"] == "goal" and float(r["start_cm"]) == 5.0]
    per_seed = {}
    for r in rows:
        if r["settled"] == "1":
            per_seed.setdefault(r["seed"], {})[r["controller"]] = r
    both = {s: c for s, c in per_seed.items() if "tabular" in c and "network" in c}

    def median(values):
        values = sorted(values)
        n = len(values)
        return (values[(n - 1) // 2] + values[n // 2]) / 2

    figures_of = {"iterations": 8.0, "settled_position_cm": 1.5}
    medians = {(c, f): median([float(r[c][f]) for r in both.values()])
               for c in ("tabular", "network") for f in figures_of}

    def distance(seed):
        return sum(((float(both[seed][c][f]) - medians[(c, f)]) / figures_of[f]) ** 2
                   for c, f in medians)
    seed = min(both, key=lambda s: (distance(s), int(s)))
    print(f"median seed {seed} of {len(both)} where both settled: " +
          ", ".join(f"{c} {f} {both[seed][c][f]} (median {m:g})" for (c, f), m in medians.items()))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--qbeamd", default="build/release/daemon/qbeamd")
    parser.add_argument("--seeds", default="1-20")
    parser.add_argument("--points", type=int, default=600)
    parser.add_argument("--refine", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="paper_rig_search.csv")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows --out already has and run only the points after them")
    parser.add_argument("--show", metavar="CSV", help="print the best points of a search")
    parser.add_argument("--median-seed", metavar="RUNS",
                        help="print the seed of a sweep's runs.csv nearest its medians")
    args = parser.parse_args()
    if args.median_seed:
        median_seed(args.median_seed)
        return 0
    if args.show:
        show(args.show, 10)
        return 0
    rng = random.Random(args.seed)
    done = []
    if args.resume:
        try:
            done = list(csv.DictReader(open(args.out)))
        except FileNotFoundError:
            pass
    tried = []
    with open(args.out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["stage", "point"] + KEYS + FIGURES + ["loss"])

        def run(stage, point):
            index = len(tried)
            if index < len(done):
                row = done[index]
                if any(str(point[k]) != row[k] for k in KEYS):
                    sys.exit(f"--resume: point {index + 1} of {args.out} is not this search's")
                fig = {k: row[k] or None for k in FIGURES}
                value = float(row["loss"])
            else:
                fig = figures(args.qbeamd, args.seeds, point)
                value = loss(fig)
            tried.append((value, point))
            writer.writerow([stage, len(tried)] + [point[k] for k in KEYS] +
                            [short(fig[k]) for k in FIGURES] + [f"{value:.4f}"])
            f.flush()
            best = min(t[0] for t in tried)
            print(f"{stage} {len(tried)}: loss {value:.2f} (best {best:.2f})", file=sys.stderr)
            return value

        for _ in range(args.points):
            run("random", draw(rng))
        for i in range(args.refine):
            tried.sort(key=lambda t: t[0])
            parent = tried[i % 5][1] if len(tried) >= 5 else tried[0][1]
            run("refine", perturb(rng, parent))
        ranked = sorted(tried, key=lambda t: t[0])[:NEIGHBOURHOOD_POINTS]
        means = []
        for value, point in ranked:
            losses = [value]
            for _ in range(NEIGHBOURS):
                losses.append(run("neighbour", perturb(rng, point, 0.05, 0.0)))
            means.append((sum(losses) / len(losses), value, point))
        mean, value, chosen = min(means, key=lambda m: m[0])
        for key, values in CHOICES.items():
            for other in values:
                if other != chosen[key]:
                    run("flip", dict(chosen, **{key: other}))
    show(args.out, 5)
    print(f"chosen: mean loss {mean:.2f} over it and {NEIGHBOURS} neighbours "
          f"(its own {value:.2f}): " + " ".join(f"{k}={chosen[k]}" for k in KEYS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
