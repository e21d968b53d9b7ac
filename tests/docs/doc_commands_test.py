#!/usr/bin/env python3
"""Every command line of README.md and docs/*.md, run as a person would type it.

The daemon is started with the README's own command (the simulated plant at --sim-speed 10; only
its port and state directory are chosen here). Then every `curl` line of the ```sh blocks runs,
in the order the documents give them, through bash exactly as written: only the address
(http://127.0.0.1:8080, localhost:8080, $API) points at that daemon, and files the lines write
or read live in a scratch directory. Each must exit 0, answer a 2xx status and answer within the
time limit (1 s; streams: a first event within it). Lines `$ qbeamd …` followed by the output
they print are run and compared with it. A document line that no longer runs fails the suite.

The time limit follows the timing tests' rule (docs/DEVELOPING.md): a thread beside the lines
watches for the machine stalling. A line over the limit while the machine stalled for more than
STALL_S is the machine's doing: a line that only reads is run once more, and over the limit
again (stalled or not) it fails; a line that changes something is not run twice, and is
reported as slow under a stall without failing (its exit status and HTTP status still must
be right). A line over the limit with no stall beside it fails.

Usage: doc_commands_test.py QBEAMD SOURCE_DIR [--time-limit-s 1]
"""

import argparse
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
from qbeam_http import call as _call, free_port  # noqa: E402


def request(base, method, path, body=None):
    return _call(base, method, path, body, timeout=30)


STALL_S = 0.25  # a quarter of the limit: a stall that long could explain a line over it


class StallWatch:
    """A thread that sleeps 10 ms at a time and records each wake-up more than STALL_S late."""

    def __init__(self):
        self.stalls = []  # (monotonic time of the wake-up, seconds late)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.watch, daemon=True)
        self.thread.start()

    def watch(self):
        while not self.stop.is_set():
            before = time.monotonic()
            time.sleep(0.01)
            late = time.monotonic() - before - 0.01
            if late > STALL_S:
                self.stalls.append((time.monotonic(), late))

    def worst_since(self, started):
        """The longest stall that ended after `started`, in seconds (0 when none)."""
        return max((late for at, late in self.stalls if at >= started), default=0.0)


# Lines that cannot run here, each with the reason; everything else runs.
NEEDS_HARDWARE = {
    "qbeamd serve --plant firmata --serial /dev/qbeam-arduino --set serve.start_mode=idle":
        "the rig itself (tests/api/rig_api_test.cpp drives the same serve on a fake board)",
    "qbeamd ports": "an Arduino on USB (what it lists is this machine's ports)",
    "curl -s -X POST $API/commissioning $J -d '{\"hold_s\": 60}'":
        "the rig (tests/api/commission_test.cpp commissions the fake board with this request)",
    "curl -s -X POST $API/commissioning/stop":
        "a commissioning under way (tests/api/commission_test.cpp stops one in step 1)",
}


def sh_blocks(path):
    """The ```sh blocks of a Markdown file: lists of (line number, logical line)."""
    blocks, current, start = [], None, 0
    pending = ""
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if current is None:
            if line.strip() in ("```sh", "```bash", "```console"):
                current = []
            continue
        if line.strip() == "```":
            blocks.append(current)
            current = None
            continue
        if pending:
            pending += "\n" + line
        else:
            pending, start = line, number
        if pending.endswith("\\") or not balanced(pending):
            continue
        current.append((start, pending))
        pending = ""
    return blocks


def balanced(text):
    try:
        shlex.split(text, comments=True)
        return True
    except ValueError:
        return False


def wait_ready(base, seconds=20):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(base + "/api/v1/status", timeout=1) as r:
                return json.load(r)
        except OSError:
            time.sleep(0.1)
    raise SystemExit(f"the daemon did not answer on {base} within {seconds} s")


def prepare(base, qbeamd, scratch):
    """A learned state, so that every documented line has something to act on: session 1 of
    three short trials (trials s0001-t0001..3), an identification of 12 s, then the Q table and
    network of the paper's
    protocol learned offline on seed 2 (docs/HARDWARE.md: they pass the gate), as a bench would
    have them after a deployment."""
    request(base, "POST", "/api/v1/trials",
            {"trials": 3, "max_iterations": 60, "settle_iterations": 5, "seed": 2})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        status = request(base, "GET", "/api/v1/status")
        session = status["learning"]["session"]
        if session and session["state"] == "completed" and status["controllers"]["network"]:
            break
        time.sleep(0.1)
    else:
        raise SystemExit("the preparing session did not complete: " + json.dumps(status))
    # An identification, so that the documented profile download has one to serve.
    request(base, "POST", "/api/v1/identification", {"duration_s": 12, "seed": 3})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        identification = request(base, "GET", "/api/v1/identification")
        if identification["state"] not in ("recording", "fitting"):
            break
        time.sleep(0.1)
    if identification["state"] != "completed":
        raise SystemExit("the preparing identification did not complete: " +
                         json.dumps(identification)[:400])
    learned = scratch / "prepared"
    subprocess.run([qbeamd, "experiment", "--preset", "paper", "--seed", "2", "--out",
                    str(learned)], check=True, stdout=subprocess.DEVNULL)
    deploy = subprocess.run([qbeamd, "deploy", str(learned), "--to", base, "--mode", "none"],
                            capture_output=True, text=True)
    if deploy.returncode != 0 or "FAILED" in deploy.stdout:
        raise SystemExit("the prepared controllers were not deployed: " + deploy.stdout +
                         deploy.stderr)


class Runner:
    def __init__(self, args):
        self.args = args
        self.source = Path(args.source_dir)
        self.scratch = Path(tempfile.mkdtemp(prefix="qbeam_docs_"))
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.failures = []
        self.machine = StallWatch()
        self.slow_under_stall = []
        self.passed = 0
        self.skipped = 0
        # `curl` on PATH is a wrapper that adds only the status code, on stderr: the line's own
        # output stays as written.
        bin_dir = self.scratch / "bin"
        bin_dir.mkdir()
        real_curl = shutil.which("curl")
        if real_curl is None:
            raise SystemExit("curl is not installed")
        qbeamd_link = bin_dir / "qbeamd"
        qbeamd_link.symlink_to(Path(args.qbeamd).resolve())
        wrapper = bin_dir / "curl"
        wrapper.write_text(
            "#!/bin/sh\nexec " + shlex.quote(real_curl) +
            " \"$@\" -w '%{stderr}qbeam-status:%{http_code}\\n'\n")
        wrapper.chmod(0o755)
        self.env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}")

    def address(self, line):
        """The documented address, pointed at this daemon; the only change to a line."""
        line = line.replace("http://127.0.0.1:8080", self.base)
        return re.sub(r"(?<![\w/])localhost:8080", f"127.0.0.1:{self.port}", line)

    def prepare_state(self):
        """Before the README's daemon: a daemon of its own (idle, fast) learns session 1 into the
        same state directory, as an earlier run on the bench would have."""
        port = free_port()
        with open(self.scratch / "prepare.log", "w") as log:
            daemon = subprocess.Popen(
                [self.args.qbeamd, "serve", "--sim-speed", "100", "--set",
                 "serve.start_mode=idle", "--set", "learn.until=trials", "--http",
                 f"127.0.0.1:{port}", "--state-dir",
                 str(self.scratch / "state")], stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT)
            try:
                base = f"http://127.0.0.1:{port}"
                wait_ready(base)
                prepare(base, self.args.qbeamd, self.scratch)
            finally:
                daemon.send_signal(signal.SIGTERM)
                daemon.wait(timeout=10)

    def start_daemon(self):
        readme = (self.source / "README.md").read_text()
        match = re.search(r"&& (\./build/release/daemon/qbeamd serve[^\n`]*)", readme)
        if not match:
            raise SystemExit("README.md: no './build/release/daemon/qbeamd serve' command")
        words = shlex.split(match.group(1))[1:]  # the binary under test stands for the path
        words += ["--http", f"127.0.0.1:{self.port}", "--state-dir", str(self.scratch / "state")]
        self.daemon_log = open(self.scratch / "qbeamd.log", "w")
        self.daemon = subprocess.Popen([self.args.qbeamd] + words, stdin=subprocess.DEVNULL,
                                       stdout=self.daemon_log, stderr=subprocess.STDOUT)
        print("daemon:", " ".join(words))
        wait_ready(self.base)

    def stop_daemon(self):
        self.daemon.send_signal(signal.SIGTERM)
        try:
            code = self.daemon.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.daemon.kill()
            code = "killed after 10 s"
        if code != 0:
            self.failures.append(f"the daemon exited with {code} after SIGTERM")

    def end_session(self):
        """Not a documented line: stops a session or an identification an earlier line started,
        so that the next line that starts one is not refused for it."""
        mode = request(self.base, "GET", "/api/v1/status")["mode"]
        if mode == "learn":
            request(self.base, "POST", "/api/v1/trials/stop", {})
        elif mode == "identify":
            request(self.base, "POST", "/api/v1/identification/stop", {})

    def fail(self, where, line, why, output=""):
        self.failures.append(f"{where}: {line}\n    {why}\n    {output.strip()[:400]}")
        print(f"FAIL {where}: {why}")

    @staticmethod
    def changes_something(line):
        return bool(re.search(r"-X\s*(POST|PUT|DELETE|PATCH)|\s(-d|--data\S*|-T|-F)\s", line))

    def run_curl(self, where, line, env, again=False):
        streaming = " -N " in f" {line} "
        command = self.address(line)
        started = time.monotonic()
        proc = subprocess.Popen(["bash", "-c", "set -o pipefail; " + command], cwd=self.scratch,
                                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        limit = self.args.time_limit_s
        if streaming:
            # A stream never ends: it must bring a first event within the limit; then it is closed.
            first = proc.stdout.readline() if self.readable(proc, limit) else ""
            took = time.monotonic() - started
            if not re.match(r"^(retry|id|data|event):|^:", first):
                first = ""  # not Server-Sent Events
            os.killpg(proc.pid, signal.SIGTERM)
            rest, err = proc.communicate()
            if first and took > limit and self.stalled_over(where, line, env, started, again):
                return
            if not first or took > limit:
                self.fail(where, line, f"no event within {limit} s", err)
                return
            self.passed += 1
            print(f"ok   {where}: first event in {took * 1000:.0f} ms")
            return
        try:
            out, err = proc.communicate(timeout=max(limit * 10, 10))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, err = proc.communicate()
        took = time.monotonic() - started
        codes = re.findall(r"qbeam-status:(\d{3})", err)
        if proc.returncode != 0:
            self.fail(where, line, f"exit {proc.returncode}", err + out)
        elif not codes or any(not c.startswith("2") for c in codes):
            self.fail(where, line, f"status {', '.join(codes) or 'none'}", out)
        elif took > limit and self.stalled_over(where, line, env, started, again):
            return
        elif took > limit:
            self.fail(where, line, f"answered in {took:.2f} s (limit {limit} s)", out)
        else:
            self.passed += 1
            print(f"ok   {where}: {codes[-1]} in {took * 1000:.0f} ms")

    def stalled_over(self, where, line, env, started, again):
        """A line over the limit: True when the machine stalled meanwhile and the rule says what
        to do instead of failing (run a reading line once more; pass a changing one as slow)."""
        stall = self.machine.worst_since(started)
        if stall <= STALL_S or again:
            return False  # no stall: the line's own failure; a second time: fails either way
        if self.changes_something(line):
            self.slow_under_stall.append(f"{where}: over the limit while the machine stalled "
                                         f"{stall:.2f} s; it changes something, so not run twice")
            self.passed += 1
            print(f"slow {where}: the machine stalled {stall:.2f} s; counted, not failed")
            return True
        print(f"again {where}: over the limit while the machine stalled {stall:.2f} s")
        self.run_curl(where, line, env, again=True)
        return True

    @staticmethod
    def readable(proc, seconds):
        import select
        ready, _, _ = select.select([proc.stdout], [], [], seconds)
        return bool(ready)

    def run_documents(self):
        env = dict(self.env)
        documents = [self.source / "README.md"] + sorted((self.source / "docs").glob("*.md"))
        for doc in documents:
            name = doc.relative_to(self.source)
            for block in sh_blocks(doc):
                for number, line in block:
                    where = f"{name}:{number}"
                    text = re.sub(r"\s+#.*$", "", line).strip()  # a trailing comment
                    assignment = re.match(r"^([A-Z]+)=(.*)$", text)
                    if assignment:  # API=… and J=… set for the lines after them, as in a shell
                        env[assignment.group(1)] = self.address(shlex.split(assignment.group(2))[0])
                        continue
                    if text in NEEDS_HARDWARE:
                        self.skipped += 1
                        print(f"skip {where}: needs {NEEDS_HARDWARE[text]}")
                    elif text.startswith("curl "):
                        if re.search(r"-X ?POST \S*/(trials|identification)(\s|$)", text):
                            self.end_session()  # one at a time; the docs' lines each start one
                        self.run_curl(where, text, env)

    def run_transcripts(self):
        """`$ qbeamd …` lines with the output that follows them in the same block."""
        for doc in sorted((self.source / "docs").glob("*.md")) + [self.source / "README.md"]:
            name = doc.relative_to(self.source)
            lines = doc.read_text().splitlines()
            for i, line in enumerate(lines):
                if not line.startswith("$ qbeamd "):
                    continue
                if line[2:] in NEEDS_HARDWARE:
                    self.skipped += 1
                    print(f"skip {name}:{i + 1}: needs {NEEDS_HARDWARE[line[2:]]}")
                    continue
                expected = []
                for follow in lines[i + 1:]:
                    if follow.startswith("$ ") or follow.startswith("```"):
                        break
                    expected.append(follow)
                # A transcript may be a whole sweep (qbeamd experiment --seeds 21-220: 6 s in
                # release on a quiet day, over 60 s on a loaded one); a sanitized binary runs it
                # several times slower. The bound only catches a hang.
                # As the curl lines: a transcript that talks to a daemon (qbeamd deploy --to …)
                # talks to this one.
                where = f"{name}:{i + 1}"
                bound_s = 180 * self.args.time_limit_s
                try:
                    proc = subprocess.run(["bash", "-c", self.address(line[2:])],
                                          cwd=self.scratch, env=self.env,
                                          capture_output=True, text=True, timeout=bound_s)
                except subprocess.TimeoutExpired:
                    self.fail(where, line, f"did not finish in {bound_s:.0f} s", "")
                    continue
                said = (proc.stdout + proc.stderr).splitlines()
                missing = [e for e in expected if e.strip() and e not in said]
                if missing:
                    self.fail(where, line, "printed something else", "\n".join(said[:10]))
                else:
                    self.passed += 1
                    print(f"ok   {where}: prints what the document shows")

    def run(self):
        try:
            self.prepare_state()
            self.start_daemon()
            # The README's daemon on a state directory that holds what was learned resumes with it
            # (the README says so): it balances with the network if that passes the gate, with
            # the gate's fallback (LQR) if not; it does not learn again.
            def resumed():
                status = request(self.base, "GET", "/api/v1/status")
                gate = status["learning"]["gate"]
                return gate is not None and status["mode"] == gate["chosen"] and \
                    gate["chosen"] in ("network", "lqr")
            wait_resumed = time.monotonic() + 10
            while not resumed():
                if time.monotonic() > wait_resumed:
                    raise SystemExit("the README's daemon did not resume with the saved network "
                                     "or the gate's fallback")
                time.sleep(0.05)
            self.run_documents()
            self.end_session()  # a transcript may put a Q table in, which learning refuses
            self.run_transcripts()
            self.stop_daemon()
        finally:
            if self.daemon.poll() is None:
                self.daemon.kill()
            self.daemon_log.close()
            if self.failures or sys.exc_info()[0] is not None:
                print("--- qbeamd's log ---")
                print((self.scratch / "qbeamd.log").read_text()[-3000:])
            shutil.rmtree(self.scratch, ignore_errors=True)
        for s in self.slow_under_stall:
            print("SLOW UNDER A STALL", s)
        for f in self.failures:
            print("FAILED", f)
        print(f"{self.passed} passed, {len(self.failures)} failed, {self.skipped} skipped")
        return 1 if self.failures else 0


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("qbeamd")
    parser.add_argument("source_dir")
    parser.add_argument("--time-limit-s", type=float, default=1.0)
    sys.exit(Runner(parser.parse_args()).run())


if __name__ == "__main__":
    main()
