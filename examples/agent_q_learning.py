#!/usr/bin/env python3
"""The paper's tabular Q-learning, in numpy, as an agent of one's own (docs/AGENTS.md).

It drives a running qbeamd through QbeamEnv: lock-step on the simulated plant (as fast as it
learns), or the real clock on a rig. The learner is the paper's Table 2 as the daemon runs it
with the paper preset: the ball's position in 5 levels of 8 cm, 10 beam angles over +-20 deg
(both ends included), Q(s, a) := R(s) + gamma max Q(s', .) with R of eq. 7 and gamma 0.99
(eq. 8), the greedy action (the lowest angle of equal ones), Q starting at 0, trials that end
once the ball has held the goal state for learn.settle_iterations periods or after
learn.max_iterations, and, as in the paper, a trial that goes on when the ball is at an end stop.

It learns in rounds of --trials trials until the greedy policy holds the ball: settled in the goal
state from each of the six starts of the daemon's gate (2, 5, 10, 30, 35 and 38 cm of 40), tried
through the same environment. With --seed S the first round meets the daemon's own session with
that seed (POST /api/v1/trials {"trials": 20, "seed": S}) start for start and noise for noise,
and --q-out writes its Q as GET /api/v1/q does, to compare:

    qbeamd serve --set serve.start_mode=idle &
    examples/agent_q_learning.py --seed 1 --q-out agent_q.json

--q-in starts from a Q written by --q-out (or by GET /api/v1/q); with --trials 0 the agent only
tries its greedy policy from the six starts: a table learned in lock-step on the simulated
plant, tried on a rig on the real clock.
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

import numpy as np  # noqa: E402

from qbeam import AgentError, QbeamEnv  # noqa: E402

GATE_STARTS = (0.05, 0.125, 0.25, 0.75, 0.875, 0.95)  # of the beam, as the daemon's gate


class PaperLearner:
    """Table 2's learner on the daemon's grid (core/learning_space.cpp, q_agent.cpp)."""

    def __init__(self, beam_length_m, action_limit_rad, position_levels=5, action_levels=10,
                 gamma=0.99):
        self.beam_length_m = beam_length_m
        self.levels = position_levels
        self.width = beam_length_m / position_levels
        n = action_levels
        lo, hi = -action_limit_rad, action_limit_rad
        self.angles = np.array([lo + (hi - lo) * i / (n - 1) for i in range(n)])
        self.gamma = gamma
        self.q = np.zeros((position_levels, action_levels))
        self.visits = np.zeros((position_levels, action_levels), dtype=np.int64)

    def state(self, position_m):
        scaled = np.floor(position_m / self.width)
        if not scaled >= 0.0:
            return 0
        return int(min(scaled, self.levels - 1))

    def greedy(self, s):
        return int(np.argmax(self.q[s]))  # the first of equal ones, as tie_break=first

    def update(self, s, a, reward, s_next):
        # Eq. 8: Q(x, theta) := R(x) + gamma max_theta' Q(x', theta')
        self.q[s, a] = reward + self.gamma * self.q[s_next].max()
        self.visits[s, a] += 1

    def load(self, path):
        """Q and its visit counts from a file of --q-out's (or GET /api/v1/q's) form."""
        try:
            with open(path) as f:
                document = json.load(f)
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: {e}") from None
        shape = self.q.shape
        if not isinstance(document, dict) or "values" not in document:
            raise ValueError(f"{path}: no 'values' (Q's rows, one per position level)")
        for key in [k for k in ("values", "visits") if k in document]:
            try:
                table = np.array(document[key], dtype=float)
            except (KeyError, TypeError, ValueError):
                raise ValueError(f"{path}: {key!r} is not a table of numbers") from None
            if table.shape != shape:
                raise ValueError(f"{path}: {key!r} is {'x'.join(map(str, table.shape))}; this "
                                 f"daemon's grid is {shape[0]} positions x {shape[1]} angles")
            if not np.isfinite(table).all():
                raise ValueError(f"{path}: {key!r} holds a value that is not a finite number")
            if key == "values":
                self.q = table
            else:
                self.visits = table.astype(np.int64)


def trial(env, learner, seed=None):
    """One learning trial; how it ended and its length."""
    obs, info = env.reset(seed=seed)
    s = learner.state(obs[0])
    reward = env.last_observation.reward
    while True:
        a = learner.greedy(s)
        obs, next_reward, terminated, truncated, info = env.step(learner.angles[a])
        s_next = learner.state(obs[0])
        learner.update(s, a, reward, s_next)
        if terminated or truncated:
            return info["end"], info["iteration"]
        s, reward = s_next, next_reward


def holds(env, learner):
    """From how many of the gate's starts the greedy policy settles in the goal state."""
    settled = 0
    for fraction in GATE_STARTS:
        start_m = fraction * learner.beam_length_m
        obs, _ = env.reset(options={"start_m": start_m})
        while True:
            a = learner.greedy(learner.state(obs[0]))
            obs, _, terminated, truncated, info = env.step(learner.angles[a])
            if terminated or truncated:
                settled += info["end"] == "settled"
                print(f"  from {100 * start_m:.1f} cm: {info['end']} after {info['iteration']} "
                      "iterations", flush=True)
                break
    return settled


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--socket", help="the daemon's agent socket (default: "
                        "$QBEAM_AGENT_SOCKET, else state/agent.sock)")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--seed", type=int, help="seeds the first trial's start and noise")
    parser.add_argument("--trials", type=int, default=20,
                        help="trials per round (paper: 20; 0: only try the greedy policy)")
    parser.add_argument("--rounds", type=int, default=12,
                        help="rounds at most; a fresh Q every 4 (as learn.restart_rounds)")
    parser.add_argument("--q-out", help="write Q and visits as GET /api/v1/q writes them (its "
                        "values and visits) after each round, before its policy is tried")
    parser.add_argument("--q-in", help="start from this Q (a file of --q-out's or GET "
                        "/api/v1/q's); with --trials 0 only the greedy policy is tried")
    args = parser.parse_args()
    if args.trials < 0 or args.rounds < 1:
        parser.error("--trials is 0 or more and --rounds 1 or more")
    try:
        env = QbeamEnv(args.socket, clock=args.clock, settle_ends=True, end_stops_end=False)
    except AgentError as e:
        sys.exit(f"agent_q_learning: {e}")
    w = env.welcome
    print(f"connected: period {w.period_s} s on the {args.clock} clock ({w.plant}), trials of at "
          f"most {w.max_iterations} iterations", flush=True)
    learner = PaperLearner(w.beam_length_m, w.action_limit_rad)
    if args.q_in:
        try:
            learner.load(args.q_in)
        except ValueError as e:
            env.close()
            sys.exit(f"agent_q_learning: --q-in {e}")
        print(f"from the Q in {args.q_in}", flush=True)
    started = time.monotonic()
    steps = 0
    passed = 0
    try:
        for round_index in range(args.rounds):
            if round_index > 0 and round_index % 4 == 0:
                learner = PaperLearner(w.beam_length_m, w.action_limit_rad)
            for k in range(args.trials):
                seed = args.seed if (round_index == 0 and k == 0) else None
                end, iterations = trial(env, learner, seed)
                steps += iterations
                print(f"round {round_index + 1}, trial {k + 1}: {end} after {iterations} "
                      "iterations", flush=True)
            if args.q_out:  # the Q the greedy policy below is tried with
                with open(args.q_out, "w") as f:
                    json.dump({"values": learner.q.tolist(), "visits": learner.visits.tolist()}, f)
            passed = holds(env, learner)
            print(f"round {round_index + 1}: the greedy policy settles from {passed} of "
                  f"{len(GATE_STARTS)} starts", flush=True)
            if passed == len(GATE_STARTS):
                break
        last = env.last_observation
        if args.clock == "realtime" and last is not None:
            print(f"real clock: {last.actions} actions applied ({last.late} of them late), "
                  f"{last.misses} periods without a fresh one", flush=True)
    except AgentError as e:
        sys.exit(f"agent_q_learning: {e}")
    finally:
        env.close()
    wall_s = time.monotonic() - started
    print(f"{'held' if passed == len(GATE_STARTS) else 'not held'}: {steps} learning steps in "
          f"{wall_s:.1f} s ({steps / wall_s:.0f} per second)")
    return 0 if passed == len(GATE_STARTS) else 1


if __name__ == "__main__":
    sys.exit(main())
