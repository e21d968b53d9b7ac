#!/usr/bin/env python3
"""timing.retry: runs once more, alone, each timing test that was inconclusive in this suite.

A timing test (tests/support/timing_judge.hpp) that missed a bound while the machine stalled
leaves a record in BUILD/test-output/timing/inconclusive/: its binary, its name and the stall.
This runs each again with QBEAM_TIMING_RETRY set to that first report; there, inconclusive again
is a failure that prints both stalls. Each verdict goes to BUILD/test-output/timing/retried/ (.ci/run
prints them). Then it prints what every timing test saw of the machine
(BUILD/test-output/timing/seen/). Exit 1 when any retry failed.

Usage: timing_retry.py BUILD_DIR
"""

import os
import subprocess
import sys
from pathlib import Path


def main():
    timing = Path(sys.argv[1]) / "test-output" / "timing"
    records = sorted((timing / "inconclusive").glob("*")) if timing.is_dir() else []
    failed = []
    for record in records:
        lines = record.read_text().splitlines()
        binary, name, report = lines[0], lines[1], "\n".join(lines[2:])
        print(f"--- {name}: inconclusive in the suite; again, alone\n{report}", flush=True)
        env = dict(os.environ, QBEAM_TIMING_RETRY=report)
        run = subprocess.run([binary, f"--gtest_filter={name}", "--gtest_color=no"], env=env,
                             capture_output=True, text=True, check=False)
        print(run.stdout + run.stderr, flush=True)
        if run.returncode != 0:
            failed.append(name)
        elif "[  SKIPPED ]" in run.stdout:
            failed.append(name)  # not expected: the retry turns inconclusive into a failure
        retried = timing / "retried"
        retried.mkdir(exist_ok=True)
        verdict = "FAILED again" if name in failed else "passed alone"
        (retried / record.name).write_text(f"{name}: {verdict}; in the suite: {report}\n")
        record.unlink()
    seen = sorted((timing / "seen").glob("*")) if timing.is_dir() else []
    print(f"What the {len(seen)} timing tests of this suite saw of the machine "
          f"(a 1 ms SCHED_FIFO thread on each CPU beside each test):")
    for s in seen:
        for line in s.read_text().splitlines():
            print(f"  {line}")
    print(f"timing: {len(records)} inconclusive in the suite, retried alone: "
          f"{len(records) - len(failed)} passed, {len(failed)} failed"
          + (" (" + ", ".join(failed) + ")" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
