#!/usr/bin/env python3
"""docs/HARDWARE.md's "Without a rig" walkthrough, run as written: the emulated Uno, then qbeamd
on it, then the ball held at 20 cm by PID through the API.

The two lines of the section's sh block run through bash from the source directory. Only these
change: ./build/release/ becomes the build directory under test, /tmp/qbeam-uno and
/tmp/qbeam-uno-state become scratch paths, and the daemon gets --http on a free port (its default,
8080, may be another daemon's). A line the section no longer has, or one that does not do what
the section says, fails the test.

Usage: walkthrough_test.py BUILD_DIR SOURCE_DIR
"""

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
from qbeam_http import call as _call, free_port  # noqa: E402


def call(base, method, path, body=None):
    return _call(base, method, path, body, timeout=5)


def section_lines(doc):
    text = doc.read_text()
    start = text.index("## Without a rig")
    block = re.search(r"```sh\n(.*?)```", text[start:], re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def wait(what, seconds, check):
    deadline = time.monotonic() + seconds
    last = None
    while time.monotonic() < deadline:
        try:
            last = check()
            if last:
                return last
        except (OSError, ValueError):
            pass
        time.sleep(0.2)
    raise AssertionError(f"{what} not within {seconds} s (last: {last})")


def main():
    build, source = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
    lines = section_lines(source / "docs" / "HARDWARE.md")
    if len(lines) != 2 or "qbeam-uno" not in lines[0] or "qbeamd serve" not in lines[1]:
        raise AssertionError(f"the walkthrough is not the two lines this test knows: {lines}")
    scratch = Path(tempfile.mkdtemp(prefix="qbeam_uno_walk_"))
    port = free_port()

    def local(line):
        line = line.replace("./build/release/", f"{build}/")
        line = line.replace("/tmp/qbeam-uno-state", str(scratch / "state"))
        return line.replace("/tmp/qbeam-uno", str(scratch / "uno"))

    uno_line = local(lines[0]).rstrip().removesuffix("&").rstrip()
    serve_line = local(lines[1]) + f" --http 127.0.0.1:{port}"
    uno = subprocess.Popen(["bash", "-c", "exec " + uno_line], cwd=source,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    daemon = None
    try:
        wait("the emulated Uno's link", 10, lambda: (scratch / "uno").is_symlink())
        log = open(scratch / "serve.log", "w+")
        daemon = subprocess.Popen(["bash", "-c", "exec " + serve_line], cwd=source,
                                  stdout=log, stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{port}"
        status = wait("the link up", 30, lambda: (lambda s: s if s["plant"]["link"] == "up"
                                                  else None)(call(base, "GET", "/api/v1/status")))
        board = status["plant"]["board"]
        assert board["firmware"] == "StandardFirmata.ino", board
        assert board["firmware_version"] == "2.4", board
        assert board["sampling_interval_ms"] == 10, board
        log.flush()
        logged = (scratch / "serve.log").read_text()
        assert re.search(r"serial: StandardFirmata\.ino 2\.4 on /dev/pts/\d+ \(termios\), "
                         r"A0 every 10 ms, servo D9", logged), logged
        # As on the simulated plant, the daemon starts the paper's learning session once the link
        # is up (at the rig's real time: trials of up to 1000 periods of 0.3192 s); end it.
        wait("learning started", 10, lambda: call(base, "GET", "/api/v1/status")["learning"]["active"])
        call(base, "POST", "/api/v1/trials/stop")
        wait("learning stopped", 10,
             lambda: not call(base, "GET", "/api/v1/status")["learning"]["active"])
        call(base, "PUT", "/api/v1/mode", {"mode": "pid", "setpoint_cm": 20})
        held = wait("the ball held within 1 cm of 20 cm", 30, lambda: (
            lambda s: s if s["mode"] == "pid" and abs(s["position_cm"] - 20) < 1 else None)(
                call(base, "GET", "/api/v1/status")))
        print(f"link up and the ball at {held['position_cm']:.2f} cm under PID, "
              f"{board['firmware']} {board['firmware_version']}")
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(15) == 0, (scratch / "serve.log").read_text()
        daemon = None
    finally:
        if daemon is not None:
            daemon.kill()
            daemon.wait()
        uno.send_signal(signal.SIGTERM)
        out, err = uno.communicate(timeout=10)
        print(err, end="")
    assert uno.returncode == 0, err
    assert out.startswith("/dev/pts/"), out
    assert not (scratch / "uno").exists(), "qbeam-uno left its link behind"
    print("ok")


if __name__ == "__main__":
    main()
