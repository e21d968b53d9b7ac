"""qbeamd serve for the Python tests and benchmarks of the agent socket (tests/agent,
tests/bench/agent_bench.py): idle, on a free port, with a state directory of its own.

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
    from qbeam_daemon import Daemon
"""

import os
import shutil
import subprocess
import tempfile
import time
import urllib.error

from qbeam_http import call, free_port


class Daemon:
    """qbeamd serve, idle, with its own state directory (the simulated plant unless `serial`);
    `rt_priority` sets serve.rt_priority when given. Returns once the API answers and the agent
    socket is there."""

    def __init__(self, qbeamd, *sets, sim_speed=None, serial=None, rt_priority=None,
                 prefix="qbeam-agent-"):
        self.dir = tempfile.mkdtemp(prefix=prefix)
        self.state = os.path.join(self.dir, "state")
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.socket = os.path.join(self.state, "agent.sock")
        args = [qbeamd, "serve", "--http", f"127.0.0.1:{self.port}", "--state-dir", self.state,
                "--set", "serve.start_mode=idle"]
        if rt_priority is not None:
            args += ["--set", f"serve.rt_priority={rt_priority}"]
        if sim_speed is not None:
            args += ["--sim-speed", str(sim_speed)]
        if serial is not None:
            args += ["--plant", "firmata", "--serial", serial]
        for s in sets:
            args += ["--set", s]
        self.log = open(os.path.join(self.dir, "serve.log"), "w")
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SystemExit(f"qbeamd exited: {self.tail()}")
            try:
                call(self.base, "GET", "/api/v1/status", timeout=2)
                if os.path.exists(self.socket):
                    return
            except (OSError, urllib.error.URLError):
                pass
            time.sleep(0.05)
        raise SystemExit(f"qbeamd did not start: {self.tail()}")

    def status(self):
        return call(self.base, "GET", "/api/v1/status")

    def tail(self):
        self.log.flush()
        with open(os.path.join(self.dir, "serve.log")) as f:
            return f.read()[-2000:]

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)
