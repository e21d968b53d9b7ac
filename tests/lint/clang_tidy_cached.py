#!/usr/bin/env python3
"""clang-tidy over the project's sources, each file's verdict cached by what its compile sees.

The key of a file is the SHA-256 of: clang-tidy's version, the checks asked for, the .clang-tidy
file, the file's path in the tree, its compile arguments (with the source and build folders
written as placeholders) and its preprocessed text as clang sees it (clang++ -E -P with the same
arguments: every header it includes, with no line markers, so no absolute path). A file whose key
passed before is not analysed again; every other file is, and only a pass is remembered. The
cache lives outside the tree (~/.cache/qbeam-clang-tidy, or $QBEAM_TIDY_CACHE), like ccache's,
so a fresh clone of the same sources in another folder hits. On a fresh machine every file is
analysed.

Usage: clang_tidy_cached.py BUILD_DIR SOURCE_DIR REGEX [--checks=C] [--jobs=N]
Exit status: 0 when every file passes, 1 when any has a finding or fails to run.
"""

import argparse
import concurrent.futures
import hashlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path


def compile_arguments(entry):
    if "arguments" in entry:
        return list(entry["arguments"])
    return shlex.split(entry["command"])


def preprocess_arguments(args, source):
    """The compile's arguments for `clang++ -E -P` to stdout: no -o, no -c, no dependency files."""
    out = []
    skip = False
    for a in args[1:]:
        if skip:
            skip = False
            continue
        if a in ("-o", "-MF", "-MT", "-MQ"):
            skip = True
            continue
        if a in ("-c", "-MD", "-MMD") or a == source:
            continue
        out.append(a)
    return out


def key_of(entry, clang, fixed, source_dir, build_dir):
    source = entry["file"]
    args = preprocess_arguments(compile_arguments(entry), source)
    run = subprocess.run([clang, "-E", "-P", "-Wno-unknown-warning-option", *args, source],
                         cwd=entry["directory"], capture_output=True, check=False)
    if run.returncode != 0:
        return None, run.stderr.decode(errors="replace")
    digest = hashlib.sha256(fixed)
    placeholders = [(str(build_dir), "<build>"), (str(source_dir), "<source>")]
    described = []
    for a in args:
        for path, name in placeholders:
            a = a.replace(path, name)
        described.append(a)
    rel = os.path.relpath(source, source_dir)
    digest.update(json.dumps([rel, described]).encode())
    digest.update(run.stdout)
    return digest.hexdigest(), ""


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("build_dir", type=Path)
    parser.add_argument("source_dir", type=Path)
    parser.add_argument("regex")
    parser.add_argument("--checks", default="")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--clang-tidy", default=shutil.which("clang-tidy") or "clang-tidy")
    opts = parser.parse_args()

    build_dir = opts.build_dir.resolve()
    source_dir = opts.source_dir.resolve()
    tidy = opts.clang_tidy
    version = subprocess.run([tidy, "--version"], capture_output=True, check=True).stdout
    # The clang that clang-tidy is built from sees the same predefined macros it does.
    major = re.search(rb"version (\d+)", version)
    clang = shutil.which(f"clang++-{major.group(1).decode()}" if major else "clang++") or "clang++"
    config = (source_dir / ".clang-tidy").read_bytes()
    fixed = b"\0".join([version, opts.checks.encode(), config])

    cache = Path(os.environ.get("QBEAM_TIDY_CACHE",
                                Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) /
                                "qbeam-clang-tidy"))
    cache.mkdir(parents=True, exist_ok=True)

    entries = json.loads((build_dir / "compile_commands.json").read_text())
    pattern = re.compile(opts.regex)
    seen = set()
    files = []
    for e in entries:
        if pattern.search(e["file"]) and e["file"] not in seen:
            seen.add(e["file"])
            files.append(e)
    if not files:
        print(f"clang-tidy: no file matches {opts.regex} in {build_dir}/compile_commands.json")
        return 1

    def check(entry):
        started = time.monotonic()
        key, error = key_of(entry, clang, fixed, source_dir, build_dir)
        if key is None:
            return entry["file"], "error", f"preprocessing failed:\n{error}", 0.0
        if (cache / key).exists():
            return entry["file"], "cached", "", time.monotonic() - started
        command = [tidy, "-p", str(build_dir), "-quiet"]
        if opts.checks:
            command.append(f"-checks={opts.checks}")
        run = subprocess.run([*command, entry["file"]], capture_output=True, check=False)
        output = (run.stdout + run.stderr).decode(errors="replace")
        if run.returncode == 0:
            (cache / key).write_text(os.path.relpath(entry["file"], source_dir) + "\n")
            return entry["file"], "passed", "", time.monotonic() - started
        return entry["file"], "failed", output, time.monotonic() - started

    counts = {"cached": 0, "passed": 0, "failed": 0, "error": 0}
    started = time.monotonic()
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, opts.jobs)) as pool:
        for file, verdict, output, seconds in pool.map(check, files):
            counts[verdict] += 1
            rel = os.path.relpath(file, source_dir)
            if verdict in ("failed", "error"):
                print(f"clang-tidy: {rel}: {verdict}\n{output}", flush=True)
            elif verdict == "passed":
                print(f"clang-tidy: {rel}: analysed, clean ({seconds:.1f} s)", flush=True)
    print(f"clang-tidy: {len(files)} files: {counts['passed']} analysed and clean, "
          f"{counts['cached']} unchanged since a clean analysis (cache {cache}), "
          f"{counts['failed']} with findings, {counts['error']} not analysed; "
          f"{time.monotonic() - started:.0f} s")
    return 0 if counts["failed"] == 0 and counts["error"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
