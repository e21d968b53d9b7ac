#!/usr/bin/env python3
"""python/qbeam and examples/agent_q_learning.py against the real qbeamd (docs/AGENTS.md).

    tests/agent/agent_test.py QBEAMD SOURCE_DIR CASE [QBEAM_UNO]

CASE is one of:
  same_q        the example's paper learner, in lock-step, ends its first 20 trials with the Q
                table and visit counts of the daemon's own session with the same seed, exactly
  holds         the example learns in lock-step until its greedy policy settles from the gate's
                six starts (exit status 0), on a fixed seed
  realtime      a PD agent in Python on the real clock (20 ms, the simulated plant at its sim
                speed 1) holds the ball; silent past agent.deadline_misses, it loses the ball to
                the LQR, and the episode, the status and the metrics say so
  refusals      bad input on the socket and the API gets an error that names it
  pip           `pip install --no-build-isolation ./python` into a fresh venv, then a lock-step
                episode from that venv's Python
  uno           the example learns in lock-step on the simulated plant with the real clock's
                one period of delay, then its greedy policy, on the real clock, settles the
                emulated Uno's ball (StandardFirmata 2.4 in simavr, QBEAM_UNO) from each of the
                gate's six starts
"""
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "support"))
from qbeam_daemon import Daemon as SharedDaemon  # noqa: E402
from qbeam_http import call, free_port  # noqa: E402


def Daemon(qbeamd, *sets, **options):
    """The shared daemon (tests/support/qbeam_daemon.py), at SCHED_FIFO 10 as every case here."""
    return SharedDaemon(qbeamd, *sets, rt_priority=10, **options)


def check(condition, message):
    if not condition:
        raise SystemExit("FAIL: " + message)


def wait_idle(daemon, timeout_s=300):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        st = daemon.status()
        if not st["learning"]["active"] and st["mode"] != "learn":
            return st
        time.sleep(0.2)
    raise SystemExit("FAIL: the daemon's session did not end")


def case_same_q(qbeamd, source):
    import json
    daemon = Daemon(qbeamd, "learn.until=trials", sim_speed=400)
    try:
        seed = 5
        call(daemon.base, "POST", "/api/v1/trials", {"trials": 20, "seed": seed})
        wait_idle(daemon)
        theirs = call(daemon.base, "GET", "/api/v1/q")
        out = os.path.join(daemon.dir, "agent_q.json")
        run = subprocess.run([sys.executable, str(source / "examples" / "agent_q_learning.py"),
                              "--socket", daemon.socket, "--seed", str(seed), "--rounds", "1",
                              "--q-out", out], capture_output=True, text=True, timeout=300)
        check(run.returncode in (0, 1), f"the example failed: {run.stderr[-1500:]}")
        with open(out) as f:
            ours = json.load(f)
        check(ours["visits"] == theirs["visits"],
              f"visits differ:\n{ours['visits']}\n{theirs['visits']}")
        check(ours["values"] == theirs["values"],
              f"Q differs:\n{ours['values']}\n{theirs['values']}")
        updates = sum(map(sum, ours["visits"]))
        check(updates > 100, f"only {updates} updates")
        print(f"same Q and visits as the daemon's session with seed {seed}: {updates} updates")
    finally:
        daemon.stop()


def case_holds(qbeamd, source):
    daemon = Daemon(qbeamd)
    try:
        run = subprocess.run([sys.executable, str(source / "examples" / "agent_q_learning.py"),
                              "--socket", daemon.socket, "--seed", "3"],
                             capture_output=True, text=True, timeout=600)
        print(run.stdout[-800:])
        check(run.returncode == 0, f"the example did not learn to hold: {run.stdout[-600:]}"
              f"{run.stderr[-600:]}")
        check("held:" in run.stdout, "no 'held' line")
        st = daemon.status()
        check(st["agent"]["episodes"] > 20, f"episodes {st['agent']['episodes']}")
        check(not st["agent"]["connected"], "the agent still connected after it left")
        check(st["mode"] == "lqr", f"the fallback holds the ball after the agent left: {st['mode']}")
    finally:
        daemon.stop()


def case_realtime(qbeamd, source):
    """Run once more, alone, only when the machine stalled the agent past its deadline."""
    if realtime_attempt(qbeamd, source) == "stall":
        print("running once more after the host stall")
        check(realtime_attempt(qbeamd, source) != "stall", "the machine stalled the agent twice")


def realtime_attempt(qbeamd, source):
    sys.path.insert(0, str(source / "python"))
    from qbeam import QbeamEnv
    # 50 periods (1 s) of grace while the agent acts: a Python process descheduled that long is
    # the machine's stall, told apart below; the silence that follows is 3 s.
    daemon = Daemon(qbeamd, "learn.period_s=0.02", "agent.deadline_misses=50")
    try:
        env = QbeamEnv(daemon.socket, clock="realtime", settle_ends=False, max_iterations=100000)
        check(env.welcome.period_s == 0.02, f"period {env.welcome.period_s}")
        obs, info = env.reset(seed=4, options={"start_m": 0.1})
        check(abs(obs[0] - 0.1) < 0.01, f"reset to 10 cm: {obs[0]}")
        positions = []
        worst_gap_s = 0.0
        sent = time.monotonic()
        for _ in range(400):  # 8 s
            x, v, _angle = obs
            action = max(-0.3, min(0.3, 1.2 * (0.2 - x) - 0.9 * v))  # PD on the loop's velocity
            obs, _, terminated, truncated, info = env.step([action])
            now = time.monotonic()
            worst_gap_s = max(worst_gap_s, now - sent)
            sent = now
            positions.append(obs[0])
            if terminated or truncated:
                break
        if info["end"] == "fallback":
            stall = worst_gap_s >= 0.8
            print(f"the fallback took over while the agent acted; its longest gap was "
                  f"{worst_gap_s:.2f} s: {'a host stall' if stall else 'not a stall'}")
            check(stall, "the fallback took the ball from an agent that kept its deadlines")
            return "stall"
        check(info["end"] == "running", f"the episode ended: {info['end']}")
        tail = positions[-100:]
        check(all(0.16 <= x <= 0.24 for x in tail),
              f"not held in the goal state over the last 2 s: {min(tail):.3f}-{max(tail):.3f} m")
        check(info["late"] + info["actions"] > 300, f"actions {info['actions']}")
        # Silent: the LQR takes the ball after 50 periods, and the agent is told.
        time.sleep(3.0)
        obs, _, terminated, truncated, info = env.step([0.0])
        check(truncated and info["end"] == "fallback", f"after 3 s of silence: {info}")
        check(info["mode"] == "lqr", f"mode {info['mode']}")
        st = daemon.status()
        check(st["mode"] == "lqr", f"status mode {st['mode']}")
        check(st["agent"]["fallbacks"] == 1, f"fallbacks {st['agent']['fallbacks']}")
        check(st["agent"]["last_end"] == "fallback", st["agent"]["last_end"])
        check("50 periods in a row" in (st["agent"]["message"] or ""), st["agent"]["message"])
        metrics = subprocess.run(["curl", "-s", daemon.base + "/metrics"], capture_output=True,
                                 text=True).stdout
        check("qbeam_agent_fallbacks_total 1" in metrics, "the metrics' fallback count")
        print(f"held in 16-24 cm over the last 2 s; {info['misses']} periods without an action "
              f"of {info['period']}; fallback after the silence")
        env.close()
        return "ok"
    finally:
        daemon.stop()


def case_refusals(qbeamd, source):
    sys.path.insert(0, str(source / "python"))
    from qbeam import AgentError, QbeamEnv
    from qbeam import protocol
    daemon = Daemon(qbeamd)
    try:
        # PUT /mode cannot enter it.
        try:
            call(daemon.base, "PUT", "/api/v1/mode", {"mode": "agent"})
            check(False, "PUT /mode agent accepted")
        except urllib.error.HTTPError as e:
            check(e.code == 400 and "agent socket" in e.read().decode(), "PUT /mode agent")
        # Not a frame of this protocol: named, and the connection closed.
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        s.connect(daemon.socket)
        s.send(b"GET / HTTP/1.1\r\n")
        try:
            protocol.decode(s.recv(512))
            check(False, "no error frame")
        except AgentError as e:
            check(e.code == 400 and "not a qbeam agent frame" in e.message, str(e))
        s.close()
        # A bad hello: the clock named.
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        s.connect(daemon.socket)
        s.send(protocol.HELLO_FRAME.pack(protocol.MAGIC, protocol.HELLO, protocol.VERSION, 7, 1,
                                         0, 0, b""))
        try:
            protocol.decode(s.recv(512))
            check(False, "no error frame")
        except AgentError as e:
            check("clock 7" in e.message, str(e))
        s.close()
        # One agent at a time; step before reset; a start off the beam; a NaN angle.
        env = QbeamEnv(daemon.socket)
        try:
            QbeamEnv(daemon.socket)
            check(False, "a second agent was taken")
        except AgentError as e:
            check(e.code == 409 and "another agent" in e.message, str(e))
        try:
            env.step([0.0])
            check(False, "step before reset")
        except AgentError as e:
            check("reset" in e.message, str(e))
        try:
            env.reset(options={"start_m": 0.9})
            check(False, "a start off the beam")
        except AgentError as e:
            check("not on the beam" in e.message, str(e))
        env.reset(seed=1)
        env._sock.send(protocol.act(0, float("nan")))
        try:
            env._receive()
            check(False, "a NaN angle")
        except AgentError as e:
            check("not a finite number" in e.message, str(e))
        env.close()
        print("every refusal named what was wrong")
    finally:
        daemon.stop()
    # A daemon with a token: a hello without it is refused.
    token_dir = tempfile.mkdtemp()
    token_file = os.path.join(token_dir, "token")
    with open(token_file, "w") as f:
        f.write("s3cret\n")
    os.environ.pop("QBEAM_API_TOKEN", None)
    daemon = Daemon(qbeamd)
    daemon.stop()
    port = free_port()
    state = os.path.join(token_dir, "state")
    proc = subprocess.Popen([qbeamd, "serve", "--http", f"127.0.0.1:{port}", "--state-dir", state,
                             "--token-file", token_file, "--set", "serve.start_mode=idle",
                             "--set", "serve.rt_priority=10"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        path = os.path.join(state, "agent.sock")
        for _ in range(300):
            if os.path.exists(path):
                break
            time.sleep(0.05)
        try:
            QbeamEnv(path, token="")
            check(False, "a hello without the token was taken")
        except AgentError as e:
            check(e.code == 401, str(e))
        env = QbeamEnv(path, token="s3cret")
        env.reset(seed=2)
        env.step([0.0])
        env.close()
        print("the token is asked for as on every write")
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        shutil.rmtree(token_dir, ignore_errors=True)


def case_pip(qbeamd, source):
    work = tempfile.mkdtemp(prefix="qbeam-pip-")
    daemon = None
    try:
        shutil.copytree(source / "python", os.path.join(work, "python"))
        venv = os.path.join(work, "venv")
        subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", venv],
                       check=True)
        pip = subprocess.run([os.path.join(venv, "bin", "pip"), "install", "-q",
                              "--no-build-isolation", os.path.join(work, "python")],
                             capture_output=True, text=True)
        check(pip.returncode == 0, f"pip install failed: {pip.stderr[-1500:]}")
        daemon = Daemon(qbeamd)
        script = ("import qbeam, sys\n"
                  "env = qbeam.QbeamEnv(sys.argv[1])\n"
                  "obs, info = env.reset(seed=1)\n"
                  "for _ in range(20):\n"
                  "    obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
                  "    if term or trunc:\n"
                  "        obs, info = env.reset()\n"
                  "print(qbeam.__file__, info['iteration'])\n"
                  "env.close()\n")
        run = subprocess.run([os.path.join(venv, "bin", "python"), "-c", script, daemon.socket],
                             capture_output=True, text=True, cwd=work, timeout=60)
        check(run.returncode == 0, f"the installed package failed: {run.stderr[-1500:]}")
        check("site-packages" in run.stdout, f"not the installed package: {run.stdout}")
        print("installed and ran:", run.stdout.strip())
    finally:
        if daemon:
            daemon.stop()
        shutil.rmtree(work, ignore_errors=True)


def case_uno(qbeamd, source, uno_exe):
    """Run once more, alone, only when the agent missed periods (the machine's stall)."""
    example = str(source / "examples" / "agent_q_learning.py")
    work = tempfile.mkdtemp(prefix="qbeam-agent-uno-")
    q_file = os.path.join(work, "q.json")
    try:
        # On the real clock an action reaches the plant a period after the reading it answers;
        # lock-step learns with that delay when the simulated plant has it (a table learned
        # without it settled the emulated Uno's ball from none of the six starts).
        daemon = Daemon(qbeamd, "plant.command_delay_s=0.3192")
        try:
            run = subprocess.run([sys.executable, example, "--socket", daemon.socket,
                                  "--seed", "3", "--q-out", q_file],
                                 capture_output=True, text=True, timeout=600)
            check(run.returncode == 0, f"it did not learn to hold in simulation: "
                  f"{run.stdout[-600:]}{run.stderr[-600:]}")
        finally:
            daemon.stop()
        print("learned in lock-step on the simulated plant:", run.stdout.strip().splitlines()[-1])
        if uno_attempt(qbeamd, source, uno_exe, example, q_file, work) == "stall":
            print("running once more after the host stall")
            check(uno_attempt(qbeamd, source, uno_exe, example, q_file, work) != "stall",
                  "the machine stalled the agent twice")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def uno_attempt(qbeamd, source, uno_exe, example, q_file, work):
    link = os.path.join(work, "uno")
    uno = subprocess.Popen([uno_exe, "--firmware",
                            str(source / "tests" / "uno" / "firmware" /
                                "StandardFirmata-2.4-uno.hex"), "--link", link],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    daemon = None
    try:
        for _ in range(200):
            if os.path.islink(link):
                break
            time.sleep(0.05)
        check(os.path.islink(link), "the emulated Uno made no link")
        # The paper's period, as the table was learned at; a trial that does not settle in 150
        # periods (48 s) ends, so that a policy that fails shows it in minutes, not in 1000
        # periods each.
        daemon = Daemon(qbeamd, "learn.max_iterations=150", serial=link)
        deadline = time.monotonic() + 60
        while not daemon.status()["plant_ready"]:
            check(time.monotonic() < deadline, f"the rig not ready: {daemon.tail()}")
            time.sleep(0.2)
        run = subprocess.run([sys.executable, example, "--socket", daemon.socket,
                              "--clock", "realtime", "--q-in", q_file, "--trials", "0",
                              "--rounds", "1"], capture_output=True, text=True, timeout=900)
        print(run.stdout)
        counts = re.search(r"real clock: (\d+) actions applied \((\d+) of them late\), (\d+) "
                           r"periods without a fresh one", run.stdout)
        check(counts is not None, f"no real-clock counts: {run.stdout[-600:]}{run.stderr[-600:]}")
        actions, late, misses = map(int, counts.groups())
        check("connected: period 0.3192 s on the realtime clock (firmata)" in run.stdout,
              "not the rig's real clock")
        if run.returncode != 0 and misses > 0:
            print(f"not held, and the agent missed {misses} periods: a host stall")
            return "stall"
        check(run.returncode == 0, f"the policy learned in simulation did not settle the emulated "
              f"Uno's ball from every start: {run.stderr[-600:]}")
        check(actions > 6 * 10, f"only {actions} actions applied")
        # The agent server sees the example's socket close a moment after the example exits.
        deadline = time.monotonic() + 10
        while (st := daemon.status())["agent"]["connected"] and time.monotonic() < deadline:
            time.sleep(0.1)
        check(st["agent"]["episodes"] == 6, f"episodes {st['agent']['episodes']}")
        check(st["mode"] == "lqr", f"the LQR holds the ball after the agent left: {st['mode']}")
        print(f"held on the emulated Uno: {actions} actions, {late} late, {misses} missed")
        return "ok"
    finally:
        if daemon is not None:
            daemon.stop()
        uno.terminate()
        uno.communicate(timeout=10)


def main():
    qbeamd, source, case = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    if case == "uno":
        case_uno(qbeamd, source, sys.argv[4])
        print("PASS")
        return
    cases = {"same_q": case_same_q, "holds": case_holds, "realtime": case_realtime,
             "refusals": case_refusals, "pip": case_pip}
    cases[case](qbeamd, source)
    print("PASS")


if __name__ == "__main__":
    main()
