#!/usr/bin/env python3
"""Remote experiment automation against a running qbeamd, with nothing but the standard library
(and python/qbeam's Client, which uses nothing else).

Learns once per seed and waits for it with a progress line: one learning session, or, when the
daemon learns until the gate passes (learn.until=gate, its default), the rounds that follow it as
sessions of their own, until a learned controller passes or the cap. Every trial of every session
goes to one CSV, with the round and which controller the gate chose at the end of the seed's
learning. Q carries over from one seed to the next; --fresh-q empties it (DELETE /api/v1/q, which
discards what the daemon has learned) before each seed. It checks first that the daemon can learn
(not in safe, no session running, the plant ready) and changes nothing when it cannot; the CSV is
rewritten whole after each seed, so a failure keeps the seeds done:

    examples/remote_experiment.py --url http://127.0.0.1:8080 --seeds 1,2,3 --trials 20 \
        --out sessions.csv

A token for mutating requests comes from --token or QBEAM_API_TOKEN.
"""
import argparse
import csv
import os
import sys
import time


# The package in python/ (docs/AGENTS.md), from the source tree when it is not installed.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from qbeam.client import ApiError, Client  # noqa: E402


def check_preconditions(client):
    """Raises ApiError naming why the daemon cannot run the sessions, before anything changes."""
    status = client.call("GET", "/api/v1/status")
    if status["fault"]["latched"]:
        raise ApiError(f"the loop is in safe ({status['fault']['reason']}): reset the fault "
                       "(POST /api/v1/fault/reset) first; nothing was changed")
    if status["learning"]["active"]:
        raise ApiError("a learning session is running: stop it (POST /api/v1/trials/stop) or let "
                       "it end first; nothing was changed")
    plant = status["plant"]
    if plant.get("link", "up") != "up":
        raise ApiError(f"the rig's link is {plant['link']}: nothing was changed")


def write_csv(path, rows):
    """All rows so far, whole: a temporary file beside `path`, then a rename."""
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(["seed", "session", "round", "trial", "iterations", "ended", "return",
                      "start_cm", "gate_chosen"])
        out.writerows(rows)
    os.replace(tmp, path)


def goes_on(session):
    """learn.until=gate: a completed round whose controllers failed; the next round follows."""
    return session.get("state") == "completed" and (session.get("outcome") or "").startswith("round ")


def run_seed(client, seed, args):
    """The seed's first session and the rounds after it: (the last session, its gate verdict,
    {session id: round}, the trials of those sessions)."""
    if args.fresh_q:
        client.call("DELETE", "/api/v1/q")
    request = {"trials": args.trials, "seed": seed}
    if args.max_iterations:
        request["max_iterations"] = args.max_iterations
    gate_on = client.call("GET", "/api/v1/config")["values"].get("serve.gate", True)
    sid = client.call("POST", "/api/v1/trials", request)["id"]
    ended_at = None
    while True:
        status = client.call("GET", "/api/v1/status")
        learning = status["learning"]
        sessions = client.call("GET", "/api/v1/trials?offset=0&limit=1")["sessions"]
        # This seed's sessions: its first, then each next round (the session after it, one round on).
        chain = [next(x for x in sessions if x["id"] == sid)]
        for x in sessions:
            if x["id"] == chain[-1]["id"] + 1 and x.get("round", 1) == chain[-1].get("round", 1) + 1:
                chain.append(x)
        current = chain[-1]
        if current["state"] not in ("pending", "running") and not goes_on(current):
            gate = learning.get("gate") or {}
            ended_at = ended_at or time.monotonic()
            # A completed session's gate verdict comes a moment after "completed", and its mode
            # once applied: waited for (at most 30 s) unless the gate is off or the session stopped.
            verdict = gate.get("session") == current["id"] and status["mode"] == gate.get("chosen")
            if (not gate_on or current["state"] != "completed" or verdict
                    or time.monotonic() - ended_at > 30.0):
                print(f"\rseed {seed}: session {current['id']} {current['state']}, "
                      f"{current['settled_trials']} of {current['trials']} trials settled"
                      + (f"; {current['outcome']}" if current.get("outcome") else "") + " " * 8)
                break
        if learning["active"]:
            round_text = f"round {current.get('round', 1)}, " if current.get("round", 1) > 1 else ""
            print(f"\rseed {seed}: {round_text}trial {learning['trial']} of {learning['trials']}, "
                  f"iteration {learning['iteration']}", end="", flush=True)
        time.sleep(args.poll_s)
    rounds = {x["id"]: x.get("round", 1) for x in chain}
    rows = []
    offset = 0
    while True:
        page = client.call("GET", f"/api/v1/trials?offset={offset}&limit=1000")
        rows += [t for t in page["trials"] if t["session"] in rounds]
        offset += len(page["trials"])
        if offset >= page["total"] or not page["trials"]:
            break
    gate = learning.get("gate") if (learning.get("gate") or {}).get("session") == current["id"] else None
    return current, gate, rounds, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated, one session each")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--max-iterations", type=int, default=0, help="0: the daemon's setting")
    parser.add_argument("--fresh-q", action="store_true",
                        help="empty Q before each seed (DELETE /api/v1/q: what the daemon learned "
                             "is discarded); without it Q carries over")
    parser.add_argument("--out", default="sessions.csv")
    parser.add_argument("--poll-s", type=float, default=0.5)
    parser.add_argument("--token", default=os.environ.get("QBEAM_API_TOKEN", ""))
    args = parser.parse_args()
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        parser.error(f"--seeds: '{args.seeds}' is not a comma-separated list of whole numbers")
    client = Client(args.url, args.token)
    rows = []
    summary = []
    try:
        check_preconditions(client)
        for seed in seeds:
            session, gate, rounds, trials = run_seed(client, seed, args)
            chosen = gate["chosen"] if gate else ""
            rows += [[seed, t["session"], rounds[t["session"]], t["trial"], t["iterations"],
                      t["ended"], t["return"], t["start_cm"], chosen] for t in trials]
            write_csv(args.out, rows)
            summary.append((seed, len(rounds), len(trials), chosen))
    except ApiError as e:
        print(f"\nremote_experiment: {e}", file=sys.stderr)
        if summary:
            print(f"remote_experiment: {args.out} keeps the {len(summary)} seeds done "
                  f"(seeds {', '.join(str(s[0]) for s in summary)})", file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    for seed, round_count, trial_count, chosen in summary:
        print(f"  seed {seed}: {round_count} round(s), {trial_count} trials; "
              f"{chosen or 'no gate'} drives")
    return 0


if __name__ == "__main__":
    sys.exit(main())
