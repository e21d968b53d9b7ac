#!/usr/bin/env python3
"""The layering of core/, api/ and daemon/, checked on every #include "…" of their sources.

Each folder is a layer and may include headers of the layers it stands on (LAYERS below, read
transitively) and of its own; any other include crosses a layer upward or sideways and fails,
with the file, the line and what the including layer may use. The build keeps most of this too
(each library exposes only its own headers), but a library that links a higher one to make an
include compile would pass the build; this check does not let it.

    layers.py [ROOT]        check the tree at ROOT (default: this checkout)
    layers.py --self-test   show that the check fails on an upward include
"""

import pathlib
import re
import sys
import tempfile

# layer: the layers it stands on. core/<concept>, api, daemon/src/<folder>.
LAYERS = {
    "core/base": [],
    "core/plant": ["core/base"],
    "core/control": ["core/plant"],
    "core/learning": ["core/control"],
    "core/network": ["core/base"],
    "core/identification": ["core/control"],
    "core/experiment": ["core/learning", "core/network"],
    "api": ["core/experiment", "core/identification"],
    "daemon/rt": ["core/base"],
    "daemon/common": ["core/experiment", "core/identification"],
    "daemon/plant": ["daemon/rt", "daemon/common"],
    "daemon/plant/firmata": ["daemon/plant"],
    "daemon/loop": ["daemon/plant"],
    "daemon/config": ["daemon/plant/firmata", "api"],
    "daemon/report": ["daemon/common"],
    "daemon/supervisor": ["daemon/loop", "daemon/config", "daemon/report"],
    "daemon/api_backend": ["daemon/supervisor"],
    "daemon/commands": ["daemon/config", "daemon/report"],
    "daemon/serve": ["daemon/api_backend"],
    "daemon/main": ["daemon/serve", "daemon/commands"],
}

INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')


def below(layer):
    """Every layer `layer` may include: itself and what it stands on, transitively."""
    seen, todo = {layer}, list(LAYERS[layer])
    while todo:
        other = todo.pop()
        if other not in seen:
            seen.add(other)
            todo.extend(LAYERS[other])
    return seen


def layer_of_file(root, path):
    rel = path.relative_to(root).parts
    if rel[0] == "core":
        return "core/" + rel[1]
    if rel[0] == "api":
        return "api"
    if rel[0] == "daemon" and rel[1] == "src":
        if len(rel) == 3:
            return "daemon/main"
        if rel[2] == "plant" and len(rel) > 4:
            return "daemon/plant/" + rel[3]
        return "daemon/" + rel[2]
    raise ValueError(f"{path}: no layer")


def layer_of_include(include, core_headers):
    parts = include.split("/")
    if parts[:2] == ["qbeam", "core"]:
        return core_headers.get(parts[2])
    if parts[:2] == ["qbeam", "api"]:
        return "api"
    if len(parts) == 1:
        return None  # beside the including file
    if parts[0] == "plant" and len(parts) > 2:
        return "daemon/plant/" + parts[1]
    return "daemon/" + parts[0]


def check(root):
    root = pathlib.Path(root)
    core_headers = {
        h.name: "core/" + h.relative_to(root / "core").parts[0]
        for h in (root / "core").glob("*/include/qbeam/core/*.hpp")
    }
    sources = [
        p
        for top in ("core", "api", "daemon/src")
        for p in sorted((root / top).rglob("*"))
        if p.suffix in (".cpp", ".hpp", ".in")
    ]
    faults = []
    for path in sources:
        layer = layer_of_file(root, path)
        if layer not in LAYERS:
            faults.append(f"{path.relative_to(root)}: its folder is no layer of tests/lint/layers.py")
            continue
        allowed = below(layer)
        for number, line in enumerate(path.read_text().splitlines(), 1):
            match = INCLUDE.match(line)
            if not match:
                continue
            target = layer_of_include(match.group(1), core_headers)
            if target is None:
                continue
            if target not in LAYERS:
                faults.append(f"{path.relative_to(root)}:{number}: \"{match.group(1)}\" is in no layer")
            elif target not in allowed:
                faults.append(
                    f"{path.relative_to(root)}:{number}: {layer} includes \"{match.group(1)}\" of "
                    f"{target}, which is not below it (it stands on: "
                    f"{', '.join(sorted(allowed - {layer})) or 'nothing'})"
                )
    return len(sources), faults


def self_test():
    """An upward include in a copy of a small tree must fail, and the same tree without it pass."""
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        (root / "core/base/include/qbeam/core").mkdir(parents=True)
        (root / "core/plant/include/qbeam/core").mkdir(parents=True)
        (root / "api").mkdir()
        (root / "daemon/src/supervisor").mkdir(parents=True)
        (root / "daemon/src/commands").mkdir(parents=True)
        (root / "core/base/include/qbeam/core/units.hpp").write_text("#pragma once\n")
        (root / "core/plant/include/qbeam/core/model.hpp").write_text(
            '#include "qbeam/core/units.hpp"\n'
        )
        (root / "daemon/src/commands/identify.hpp").write_text('#include "qbeam/core/model.hpp"\n')
        good = '#include "common/log.hpp"\n'
        (root / "daemon/src/supervisor/ident.cpp").write_text(good)
        _, faults = check(root)
        if faults:
            return f"a tree with no upward include failed: {faults}"
        (root / "daemon/src/supervisor/ident.cpp").write_text(good + '#include "commands/identify.hpp"\n')
        (root / "core/base/include/qbeam/core/units.hpp").write_text('#include "qbeam/core/model.hpp"\n')
        _, faults = check(root)
        if len(faults) != 2 or "daemon/supervisor includes" not in faults[1] or "core/base" not in faults[0]:
            return f"upward includes were not both found: {faults}"
    return None


def main():
    if sys.argv[1:] == ["--self-test"]:
        why = self_test()
        print(why or "layers: the check fails on an upward include, in core/ and in daemon/")
        return 1 if why else 0
    root = sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parents[2]
    count, faults = check(root)
    for fault in faults:
        print(fault)
    if faults:
        print(f"layers: {len(faults)} include(s) cross a layer upward (tests/lint/layers.py)")
        return 1
    print(f"layers: {count} files, every include is of its own layer or one below")
    return 0


if __name__ == "__main__":
    sys.exit(main())
