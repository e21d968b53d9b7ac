#!/usr/bin/env python3
"""The fleet-monitoring files of examples/monitoring/ against the real daemon and promtool.

- promtool accepts the alert rules and the scrape configuration, and its rule unit tests
  (qbeam-alerts.test.yml: each alert fires on the series that should raise it, none on a healthy
  rig) pass;
- every metric the rules and the Grafana dashboard query is one the real qbeamd exports on
  /metrics (a dashboard panel on a renamed metric would be silently empty), and what it exports
  passes `promtool check metrics`;
- the dashboard is a Grafana dashboard: panels with unique ids, each with a query.

Usage: monitoring_test.py QBEAMD PROMTOOL SOURCE_DIR
"""

import json
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

METRIC = re.compile(r"\bqbeam_[a-z_]+\b")


def exported_metrics(qbeamd, state_dir):
    """The metric names (histograms with their series' suffixes) of a running daemon's /metrics,
    and the exposition text itself."""
    daemon = subprocess.Popen(
        [qbeamd, "serve", "--http", "127.0.0.1:0", "--state-dir", state_dir, "--sim-speed", "20",
         "--set", "serve.start_mode=pid"],
        stderr=subprocess.PIPE, text=True)
    try:
        base = None
        deadline = time.monotonic() + 15
        while base is None and time.monotonic() < deadline:
            line = daemon.stderr.readline()
            match = re.search(r"API and dashboard on (http://127\.0\.0\.1:\d+)/", line)
            if match:
                base = match.group(1)
        assert base, "qbeamd did not start"
        time.sleep(1.0)  # a few periods: the latency histograms have samples
        text = urllib.request.urlopen(base + "/metrics", timeout=5).read().decode()
    finally:
        daemon.terminate()
        daemon.wait(timeout=15)
    names = set()
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[:2] == ["#", "TYPE"]:
            names.add(parts[2])
            if parts[3] in ("histogram", "summary"):
                names.update(parts[2] + s for s in ("_bucket", "_sum", "_count"))
    return names, text


def rule_expressions(rules_text):
    """The expr: lines of a rule file (one-line expressions, as qbeam-alerts.yml writes them)."""
    return [m.group(1) for m in re.finditer(r"^\s*expr:\s*(.+)$", rules_text, re.MULTILINE)]


def main():
    qbeamd, promtool, source = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    monitoring = source / "examples" / "monitoring"
    failures = []

    for args in (["check", "rules", "qbeam-alerts.yml"], ["test", "rules", "qbeam-alerts.test.yml"],
                 ["check", "config", "prometheus.yml"]):
        run = subprocess.run([promtool, *args], cwd=monitoring, capture_output=True, text=True)
        if run.returncode != 0:
            failures.append(f"promtool {' '.join(args)}:\n{run.stdout}{run.stderr}")
        else:
            print(f"promtool {' '.join(args)}: ok")

    with tempfile.TemporaryDirectory() as state:
        exported, text = exported_metrics(qbeamd, state)
    run = subprocess.run([promtool, "check", "metrics"], input=text, capture_output=True, text=True)
    if run.returncode != 0:
        failures.append(f"promtool check metrics:\n{run.stdout}{run.stderr}")

    queries = [("qbeam-alerts.yml", e) for e in rule_expressions((monitoring / "qbeam-alerts.yml").read_text())]
    dashboard = json.loads((monitoring / "grafana-dashboard.json").read_text())
    ids = [p["id"] for p in dashboard["panels"]]
    if len(ids) != len(set(ids)):
        failures.append(f"grafana-dashboard.json: panel ids repeat: {ids}")
    for panel in dashboard["panels"]:
        if not panel.get("targets"):
            failures.append(f"grafana-dashboard.json: panel '{panel['title']}' has no query")
        queries += [(f"grafana-dashboard.json '{panel['title']}'", t["expr"]) for t in panel.get("targets", [])]
    for variable in dashboard["templating"]["list"]:
        if isinstance(variable.get("query"), dict):
            queries.append((f"grafana-dashboard.json ${variable['name']}", variable["query"]["query"]))
    used = set()
    for where, expr in queries:
        for name in METRIC.findall(expr):
            used.add(name)
            if name not in exported:
                failures.append(f"{where}: {name} is not exported by qbeamd (in: {expr})")
    print(f"{len(queries)} queries name {len(used)} metrics, all exported: {not any('not exported' in f for f in failures)}")

    if failures:
        print("\n".join(failures))
        sys.exit(1)


if __name__ == "__main__":
    main()
