#!/usr/bin/env python3
"""Layer guard over `cargo metadata` (run by .ci/run after the build).

Fails (exit 1) when
  1. a crate under processes/ depends on another crate under processes/ — normal, build or dev
     dependency, optional or not (a process crate is a leaf: what two processes share belongs in
     crates/*), or
  2. rcmot-radar-detect, rcmot-calibrate or rcmot-track can reach rcmot-sim through normal
     dependencies with their default features (the simulator never ships in those processes).

Reachability follows features the way cargo enables them: non-optional dependencies always,
optional ones when an enabled feature names them (`dep:x`, `x`, `x/f`; `x?/f` only when x is on),
each dependency with its listed features plus its defaults unless `default-features = false`.
Every finding is printed; `--json` prints them as JSON.  Usage: tools/check-layers.py [--json]
"""

import json
import os
import subprocess
import sys

NO_SIM = ["rcmot-radar-detect", "rcmot-calibrate", "rcmot-track"]
SIM = "rcmot-sim"


def metadata():
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps", "--offline"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)


def feature_closure(pkg, features):
    """Features of `pkg` enabled by `features` (transitively through its [features] table)."""
    table = pkg["features"]
    on, todo = set(), list(features)
    while todo:
        f = todo.pop()
        if f in on:
            continue
        on.add(f)
        for item in table.get(f, []):
            if "/" not in item and not item.startswith("dep:") and item in table:
                todo.append(item)
    return on


def enabled_deps(pkg, features):
    """(dependency name, features asked of it, default features?) for the normal dependencies of
    `pkg` that are on with `features`."""
    on = feature_closure(pkg, features)
    items = [i for f in on for i in pkg["features"].get(f, [])]
    optional_on, dep_features = set(), {}
    for item in items:
        if item.startswith("dep:"):
            optional_on.add(item[4:])
        elif "/" in item:
            dep, feat = item.split("/", 1)
            weak = dep.endswith("?")
            dep = dep.rstrip("?")
            if not weak:
                optional_on.add(dep)
            dep_features.setdefault(dep, set()).add(feat)
        elif item not in pkg["features"]:
            optional_on.add(item)  # implicit feature of an optional dependency
    result = []
    for d in pkg["dependencies"]:
        if d["kind"] is not None:
            continue
        name = d.get("rename") or d["name"]
        if d["optional"] and name not in optional_on:
            continue
        feats = set(d["features"]) | dep_features.get(name, set())
        result.append((d["name"], feats, d["uses_default_features"]))
    return result


def reaches(pkgs, start, target):
    """A dependency path from `start` (default features) to `target`, or None."""
    seen = {}
    stack = [(start, frozenset(["default"]), [start])]
    while stack:
        name, feats, path = stack.pop()
        pkg = pkgs.get(name)
        if pkg is None:  # external crate: never depends on ours
            continue
        key = (name, feats)
        if key in seen:
            continue
        seen[key] = True
        for dep, dfeats, default in enabled_deps(pkg, feats):
            if dep == target:
                return path + [dep]
            f = set(dfeats)
            if default and "default" in pkgs.get(dep, {"features": {}})["features"]:
                f.add("default")
            stack.append((dep, frozenset(f), path + [dep]))
    return None


def main():
    meta = metadata()
    root = meta["workspace_root"]
    pkgs = {p["name"]: p for p in meta["packages"]}
    processes = {
        p["name"]
        for p in meta["packages"]
        if os.path.relpath(p["manifest_path"], root).startswith("processes" + os.sep)
    }
    findings = []
    for name in sorted(processes):
        for d in pkgs[name]["dependencies"]:
            if d["name"] in processes:
                kind = d["kind"] or "normal"
                how = "optional " if d["optional"] else ""
                findings.append(
                    {
                        "rule": "process-depends-on-process",
                        "crate": name,
                        "dependency": d["name"],
                        "detail": f"{how}{kind} dependency",
                    }
                )
    for name in NO_SIM:
        if name not in pkgs:
            findings.append({"rule": "missing-crate", "crate": name, "dependency": SIM,
                             "detail": "crate not in the workspace"})
            continue
        path = reaches(pkgs, name, SIM)
        if path:
            findings.append(
                {
                    "rule": "reaches-simulator",
                    "crate": name,
                    "dependency": SIM,
                    "detail": "default features: " + " -> ".join(path),
                }
            )
    if "--json" in sys.argv[1:]:
        print(json.dumps(findings, indent=2))
    else:
        print(f"layer check: {len(processes)} process crates: {', '.join(sorted(processes))}")
        for f in findings:
            print(f"  FAIL [{f['rule']}] {f['crate']} -> {f['dependency']} ({f['detail']})")
        print("layer check: ok" if not findings else f"layer check: {len(findings)} finding(s)")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
