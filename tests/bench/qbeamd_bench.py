#!/usr/bin/env python3
"""Benchmarks of the real daemon, for tests/bench/run (stdlib only; prints markdown).

  qbeamd_bench.py loop   --qbeamd PATH --seconds S [--priority 80]
      the loop's wake-up latency in qbeamd serve (1 ms period, SCHED_FIFO, PID), with wrk
      hammering GET /api/v1/status (4 connections) for the whole window; prints
      "samples p50 p99 p99.9 max overruns wrk-requests/s" (µs)
  qbeamd_bench.py aba    --qbeamd PATH --seconds S --load idle|stress|wrk
      the daemon itself beside cyclictest in one run, A-B-A: cyclictest, then qbeamd serve's own
      loop, then cyclictest again, each S seconds at 1 ms and SCHED_FIFO 80, under one load
      (nothing; stress-ng on every CPU; wrk on the API, which during the A phases a qbeamd with
      its loop at FIFO 1 answers); both histograms reach 10 ms. Prints markdown rows and ratios
  qbeamd_bench.py interference --qbeamd PATH --seconds S --load idle|wrk
      what reaches the loop's CPU while qbeamd serve runs (1 ms, SCHED_FIFO 80, PID, the loop
      pinned to the last CPU; wrk, under --load wrk, on CPU 0): the interrupts that CPU took,
      per kind (function-call IPIs,
      TLB shootdowns, rescheduling IPIs, timer), and the loop thread's page faults and context
      switches, over S seconds; prints a markdown row
  qbeamd_bench.py sse    --qbeamd PATH --seconds 60 --clients 4
      that many SSE clients at a 10 ms period (100 Hz): events, rate, sequence gaps
  qbeamd_bench.py soak   --qbeamd PATH --minutes 10
      learning sessions back to back at sim speed 20 with API readers and an SSE client:
      resident memory over time, overruns, drops, sessions, request failures
"""
import argparse
import http.client
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time


class Daemon:
    """qbeamd serve on an ephemeral port, in a scratch state directory."""

    def __init__(self, qbeamd, args):
        self.dir = tempfile.mkdtemp(prefix="qbeam-bench-")
        self.log = open(os.path.join(self.dir, "stderr"), "w+")
        self.proc = subprocess.Popen(
            [qbeamd, "serve", "--http", "127.0.0.1:0", "--state-dir", os.path.join(self.dir, "state")]
            + args, stdout=subprocess.DEVNULL, stderr=self.log)
        self.port = None
        deadline = time.time() + 20
        while time.time() < deadline and self.port is None:
            time.sleep(0.05)
            with open(self.log.name) as f:
                m = re.search(r"API and dashboard on http://127\.0\.0\.1:(\d+)/", f.read())
            if m:
                self.port = int(m.group(1))
            if self.proc.poll() is not None:
                break
        if self.port is None:
            raise SystemExit("qbeamd did not come up: " + open(self.log.name).read())

    def get(self, path, timeout=10):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        c.request("GET", path)
        r = c.getresponse()
        body = r.read()
        c.close()
        return r.status, body

    def status(self):
        return json.loads(self.get("/api/v1/status")[1])

    def post(self, path, body):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        c.request("POST", path, json.dumps(body), {"Content-Type": "application/json"})
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, data

    def rss_kib(self):
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.dir, ignore_errors=True)


def loop(args):
    d = Daemon(args.qbeamd, ["--set", "learn.period_s=0.001", "--set", "serve.start_mode=pid",
                             "--set", f"serve.rt_priority={args.priority}"])
    wrk = None
    if shutil.which("wrk"):
        wrk = subprocess.Popen(["wrk", "-t", "1", "-c", "4", "-d", f"{int(args.seconds)}s",
                                f"http://127.0.0.1:{d.port}/api/v1/status"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(args.seconds)
    s = d.status()
    rate = "n/a"
    if wrk:
        out = wrk.communicate()[0]
        m = re.search(r"Requests/sec:\s*([\d.]+)", out)
        rate = m.group(1) if m else "n/a"
    d.stop()
    w = s["loop"]["wakeup_latency_us"]
    print(f"{w['samples']} {w['p50']:.0f} {w['p99']:.0f} {w['p999']:.0f} {w['max']:.0f} "
          f"{s['loop']['overruns']} {rate}")


def cyclictest(seconds):
    """cyclictest at 1 ms, FIFO 80, one thread, histogram to 10 ms: (p50, p99, p999, max, n, late)
    in µs, late = wake-ups of 1 ms or more (a whole period)."""
    out = subprocess.run(["cyclictest", "-m", "-p", "80", "-i", "1000", "-t", "1", "-D",
                          f"{int(seconds)}", "-h", "10000", "-q"],
                         capture_output=True, text=True, check=True).stdout
    hist, mx, overflow = [], 0, 0
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit() and parts[1].isdigit():
            hist.append((int(parts[0]), int(parts[1])))
        elif line.startswith("# Max Latencies:"):
            mx = int(line.split(":")[1].split()[0])
        elif line.startswith("# Histogram Overflows:"):
            overflow = int(line.split(":")[1].split()[0])
    total = sum(n for _, n in hist) + overflow
    res = []
    for q in (0.5, 0.99, 0.999):
        rank, seen, value = int(q * (total - 1)) + 1, 0, 10000
        for us, n in hist:  # the bucket's upper edge, as the daemon's histogram reports it
            seen += n
            if seen >= rank:
                value = us + 1
                break
        res.append(value)
    late = sum(n for us, n in hist if us >= 1000) + overflow
    return (*res, mx, total, late)


def aba(args):
    stress = None
    if args.load == "stress":
        stress = subprocess.Popen(["stress-ng", "--cpu", str(os.cpu_count()), "--cpu-load", "90",
                                   "--quiet", "--timeout", f"{int(3 * args.seconds + 60)}s"])
        time.sleep(1)

    def with_wrk(port, seconds):
        return subprocess.Popen(["wrk", "-t", "1", "-c", "4", "-d", f"{int(seconds)}s",
                                 f"http://127.0.0.1:{port}/api/v1/status"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def rate(wrk):
        m = re.search(r"Requests/sec:\s*([\d.]+)", wrk.communicate()[0])
        return float(m.group(1)) if m else 0.0

    def phase_a():
        beside, wrk = None, None
        try:
            if args.load == "wrk":  # the same API load, answered by a daemon whose loop is below
                beside = Daemon(args.qbeamd, ["--set", "learn.period_s=0.001", "--set",
                                              "serve.start_mode=pid", "--set",
                                              "serve.rt_priority=1"])
                wrk = with_wrk(beside.port, args.seconds + 2)  # a missing wrk stops beside too
                time.sleep(1)
            return cyclictest(args.seconds), (rate(wrk) if wrk else None)
        finally:
            if beside:
                beside.stop()

    def phase_b():
        d = Daemon(args.qbeamd, ["--set", "learn.period_s=0.001", "--set", "serve.start_mode=pid",
                                 "--set", "serve.rt_priority=80"])
        try:
            wrk = with_wrk(d.port, args.seconds) if args.load == "wrk" else None
            time.sleep(args.seconds)
            s = d.status()
            r = rate(wrk) if wrk else None
        finally:
            d.stop()
        w = s["loop"]["wakeup_latency_us"]
        late = w["over_range"]
        return (w["p50"], w["p99"], w["p999"], w["max"], w["samples"], s["loop"]["overruns"],
                late, s["loop"]["pm_qos"]["held"]), r

    try:
        a1, r1 = phase_a()
        b, rb = phase_b()
        a2, r2 = phase_a()
    finally:
        if stress:
            stress.terminate()
            stress.wait()
    label = {"idle": "idle", "stress": "stress-ng, every CPU", "wrk": "wrk on GET /status"}[args.load]
    print(f"| {label} | A | cyclictest | {a1[4]} | {a1[0]} | {a1[1]} | {a1[2]} | {a1[3]} | "
          f"{a1[5]} wake-ups ≥ 1 ms | {'' if r1 is None else f'{r1:.0f}'} |")
    print(f"| {label} | B | qbeamd serve (PM QoS {'held' if b[7] else 'not held'}) | {b[4]} | "
          f"{b[0]:.0f} | {b[1]:.0f} | {b[2]:.0f} | {b[3]:.0f} | {b[5]} overruns, {b[6]} ≥ 10 ms | "
          f"{'' if rb is None else f'{rb:.0f}'} |")
    print(f"| {label} | A | cyclictest | {a2[4]} | {a2[0]} | {a2[1]} | {a2[2]} | {a2[3]} | "
          f"{a2[5]} wake-ups ≥ 1 ms | {'' if r2 is None else f'{r2:.0f}'} |")
    p99, p999 = (a1[1] + a2[1]) / 2, (a1[2] + a2[2]) / 2
    print(f"RATIO | {label} | {b[1] / p99:.2f} | {b[2] / p999:.2f}")


def sse_client(port, seconds, result):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    c.request("GET", "/api/v1/telemetry/stream")
    r = c.getresponse()
    last, events, gaps, gap_events = None, 0, 0, 0
    end = time.time() + seconds
    buf = b""
    while time.time() < end:
        chunk = r.fp.read1(65536) if hasattr(r.fp, "read1") else r.read(1024)
        if not chunk:
            break
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            if line.startswith(b"id: "):
                seq = int(line[4:].split(b"@")[0])  # <sequence>@<run>
                if last is not None and seq != last + 1:
                    gaps += 1
                last = seq
                events += 1
            elif line.startswith(b"event: gap"):
                gap_events += 1
    c.close()
    result.append((events, gaps, gap_events))


def sse(args):
    d = Daemon(args.qbeamd, ["--set", "learn.period_s=0.01", "--set", "serve.start_mode=pid"])
    results, threads = [], []
    for _ in range(args.clients):
        t = threading.Thread(target=sse_client, args=(d.port, args.seconds, results))
        t.start()
        threads.append(t)
    for t in threads:
        t.join()
    s = d.status()
    d.stop()
    print("| clients | seconds | events per client | rate Hz | sequence gaps | gap events | loop overruns |")
    print("|---|---|---|---|---|---|---|")
    events = [r[0] for r in results]
    print(f"| {args.clients} | {args.seconds} | {min(events)}–{max(events)} | "
          f"{min(events) / args.seconds:.1f} | {sum(r[1] for r in results)} | "
          f"{sum(r[2] for r in results)} | {s['loop']['overruns']} |")


def soak(args):
    d = Daemon(args.qbeamd, ["--sim-speed", "20", "--set", "serve.start_mode=learn",
                             "--set", "serve.after_learning=network"])
    stop = threading.Event()
    counts = {"requests": 0, "failed": 0, "sessions": 0}
    lock = threading.Lock()

    def reader(paths):
        while not stop.is_set():
            for p in paths:
                try:
                    status, _ = d.get(p)
                    ok = status == 200
                except OSError:
                    ok = False
                with lock:
                    counts["requests"] += 1
                    counts["failed"] += 0 if ok else 1
            time.sleep(0.02)

    sse_result = []
    threads = [threading.Thread(target=reader, args=(["/api/v1/status", "/api/v1/q"],)),
               threading.Thread(target=reader, args=(["/api/v1/telemetry?limit=200", "/metrics",
                                                      "/api/v1/trials?limit=20"],)),
               threading.Thread(target=sse_client, args=(d.port, args.minutes * 60, sse_result))]
    for t in threads:
        t.start()
    start = time.time()
    samples = []
    end = start + args.minutes * 60
    while time.time() < end:
        time.sleep(min(15, max(0.1, end - time.time())))
        s = d.status()
        if not s["learning"]["active"]:
            code, _ = d.post("/api/v1/trials", {"trials": 20})
            if code == 202:
                counts["sessions"] += 1
        samples.append((time.time() - start, d.rss_kib()))
    stop.set()
    s = d.status()
    trials_ended = json.loads(d.get("/api/v1/trials?limit=1")[1])["total"]
    for t in threads:
        t.join()
    d.stop()
    warm = [kib for t, kib in samples if t >= 30] or [samples[0][1]]
    print("| minutes | RSS after 30 s | RSS at end | growth | periods | overruns | missed | "
          "telemetry drops | sessions started | trials ended | API requests | failed | SSE gaps |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    ended = s["learning"]["sessions_completed"]
    print(f"| {args.minutes} | {warm[0] / 1024:.1f} MiB | {warm[-1] / 1024:.1f} MiB | "
          f"{(warm[-1] - warm[0]) / 1024:+.1f} MiB | {s['loop']['periods']} | {s['loop']['overruns']} | "
          f"{s['loop']['missed_periods']} | {s['loop']['telemetry_drops']} | "
          f"{counts['sessions'] + 1} ({ended} completed) | "
          f"{trials_ended} | {counts['requests']} | {counts['failed']} | "
          f"{sum(r[1] for r in sse_result) if sse_result else 'n/a'} |")
    print()
    print("RSS over time (s, MiB): " + ", ".join(f"{t:.0f} {kib / 1024:.1f}" for t, kib in samples))


def interrupts(cpu):
    """Per kind, this CPU's count in /proc/interrupts."""
    counts = {}
    with open("/proc/interrupts") as f:
        cpus = f.readline().split()
        column = cpus.index(f"CPU{cpu}")
        for line in f:
            parts = line.split()
            if parts and parts[0].endswith(":") and len(parts) > column + 1:
                try:
                    counts[parts[0][:-1]] = int(parts[column + 1])
                except ValueError:
                    pass
    return counts


def thread_counters(pid, name):
    """minflt, majflt, voluntary and involuntary context switches of the thread called name."""
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/comm") as f:
            if f.read().strip() != name:
                continue
        with open(f"/proc/{pid}/task/{tid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        minflt, majflt = int(fields[7]), int(fields[9])
        switches = {}
        with open(f"/proc/{pid}/task/{tid}/status") as f:
            for line in f:
                if "ctxt_switches" in line:
                    key, value = line.split(":")
                    switches[key.strip()] = int(value)
        return minflt, majflt, switches["voluntary_ctxt_switches"], \
            switches["nonvoluntary_ctxt_switches"]
    raise SystemExit(f"no thread {name} in {pid}")


def interference(args):
    cpu = os.cpu_count() - 1
    d = Daemon(args.qbeamd, ["--set", "learn.period_s=0.001", "--set", "serve.start_mode=pid",
                             "--set", "serve.rt_priority=80", "--set", f"serve.cpu={cpu}"])
    time.sleep(2)  # past start-up
    wrk = None
    try:
        s0 = d.status()
        i0, t0 = interrupts(cpu), thread_counters(d.proc.pid, "qbeam-loop")
        if args.load == "wrk":
            # wrk on CPU 0, off the loop's CPU, so that what is counted there is the daemon's.
            wrk = subprocess.Popen(["taskset", "-c", "0", "wrk", "-t", "1", "-c", "4", "-d",
                                    f"{int(args.seconds)}s",
                                    f"http://127.0.0.1:{d.port}/api/v1/status"],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            wrk.communicate()
        else:
            time.sleep(args.seconds)
        i1, t1 = interrupts(cpu), thread_counters(d.proc.pid, "qbeam-loop")
        s1 = d.status()
    finally:
        d.stop()
    per_s = {k: (i1.get(k, 0) - i0.get(k, 0)) / args.seconds for k in ("CAL", "TLB", "RES", "LOC")}
    t = [b - a for a, b in zip(t0, t1)]
    overruns = s1["loop"]["overruns"] - s0["loop"]["overruns"]
    label = {"idle": "idle", "wrk": "wrk on GET /status"}[args.load]
    print(f"| {label} | {cpu} | {per_s['CAL']:.1f} | {per_s['TLB']:.1f} | {per_s['RES']:.1f} | "
          f"{per_s['LOC']:.0f} | {t[0]} | {t[1]} | {t[2] / args.seconds:.0f} | {t[3]} | {overruns} |")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=["loop", "aba", "interference", "sse", "soak"])
    p.add_argument("--load", choices=["idle", "stress", "wrk"], default="idle")
    p.add_argument("--qbeamd", required=True)
    p.add_argument("--seconds", type=float, default=60)
    p.add_argument("--clients", type=int, default=4)
    p.add_argument("--minutes", type=float, default=10)
    p.add_argument("--priority", type=int, default=80)
    args = p.parse_args()
    {"loop": loop, "aba": aba, "interference": interference, "sse": sse,
     "soak": soak}[args.what](args)


if __name__ == "__main__":
    main()
