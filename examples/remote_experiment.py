#!/usr/bin/env python3
"""Remote experiment automation against a running qbeamd, with nothing but the standard library.

Runs one learning session per seed (each from a fresh Q unless --keep-q), waits for each with a
progress line, and writes every trial of every session to one CSV. It checks first that the
daemon can learn (not in safe, no session running, the plant ready) and changes nothing when it
cannot; the CSV is rewritten whole after each session, so a failure keeps the sessions done:

    examples/remote_experiment.py --url http://127.0.0.1:8080 --seeds 1,2,3 --trials 20 \
        --out sessions.csv

A token for mutating requests comes from --token or QBEAM_API_TOKEN.
"""
import argparse
import csv
import json
import os
import sys
import time
import urllib.error
import urllib.request


class ApiError(Exception):
    pass


class Client:
    def __init__(self, url, token):
        self.url = url.rstrip("/")
        self.token = token

    def call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.url + path, data=data, method=method)
        if data is not None:
            request.add_header("Content-Type", "application/json")
        if self.token and method != "GET":
            request.add_header("Authorization", "Bearer " + self.token)
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                return json.loads(response.read() or b"null")
        except urllib.error.HTTPError as e:
            try:
                error = json.loads(e.read())["error"]
                raise ApiError(f"{method} {path}: {e.code} {error['code']}: {error['message']}")
            except (ValueError, KeyError):
                raise ApiError(f"{method} {path}: HTTP {e.code}") from None
        except urllib.error.URLError as e:
            raise ApiError(f"{method} {path}: cannot reach {self.url} ({e.reason})") from None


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
        out.writerow(["seed", "session", "trial", "iterations", "ended", "return", "start_cm"])
        out.writerows(rows)
    os.replace(tmp, path)


def run_session(client, seed, args):
    if not args.keep_q:
        client.call("DELETE", "/api/v1/q")
    request = {"trials": args.trials, "seed": seed}
    if args.max_iterations:
        request["max_iterations"] = args.max_iterations
    session = client.call("POST", "/api/v1/trials", request)
    sid = session["id"]
    while True:
        status = client.call("GET", "/api/v1/status")
        learning = status["learning"]
        current = learning["session"] or {}
        if current.get("id") == sid and current.get("state") not in ("pending", "running"):
            print(f"\rseed {seed}: session {sid} {current['state']}, "
                  f"{current['settled_trials']} of {current['trials']} trials settled" + " " * 20)
            break
        if learning["active"]:
            print(f"\rseed {seed}: trial {learning['trial']} of {learning['trials']}, "
                  f"iteration {learning['iteration']}", end="", flush=True)
        time.sleep(args.poll_s)
    rows = []
    offset = 0
    while True:
        page = client.call("GET", f"/api/v1/trials?offset={offset}&limit=1000")
        rows += [t for t in page["trials"] if t["session"] == sid]
        offset += len(page["trials"])
        if offset >= page["total"] or not page["trials"]:
            break
    return current, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated, one session each")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--max-iterations", type=int, default=0, help="0: the daemon's setting")
    parser.add_argument("--keep-q", action="store_true", help="carry Q over between sessions")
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
            session, trials = run_session(client, seed, args)
            rows += [[seed, t["session"], t["trial"], t["iterations"], t["ended"], t["return"],
                      t["start_cm"]] for t in trials]
            write_csv(args.out, rows)
            summary.append((seed, session["settled_trials"], session["trials"]))
    except ApiError as e:
        print(f"\nremote_experiment: {e}", file=sys.stderr)
        if summary:
            print(f"remote_experiment: {args.out} keeps the {len(summary)} sessions done "
                  f"(seeds {', '.join(str(s) for s, _, _ in summary)})", file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    for seed, settled, trials in summary:
        print(f"  seed {seed}: {settled}/{trials} settled")
    return 0


if __name__ == "__main__":
    sys.exit(main())
