#!/usr/bin/env python3
"""Fail when a ctmpc crate depends sideways or backwards.

The layering is ctmpc-model -> ctmpc-metric -> ctmpc-geodesic -> ctmpc-mpc -> ctmpc-sim:
a crate may depend (normal, build or dev) only on crates to its left. ctmpc-lapack sits
below everything and only ctmpc-metric may depend on it directly. The facade `ctmpc` may
depend on all of them. Reads `cargo metadata`.
"""
import json
import subprocess
import sys

ORDER = ["ctmpc-model", "ctmpc-metric", "ctmpc-geodesic", "ctmpc-mpc", "ctmpc-sim"]
RANK = {name: i for i, name in enumerate(ORDER)}
RANK["ctmpc-lapack"] = -1
LAPACK_USERS = {"ctmpc-metric", "ctmpc"}

meta = json.loads(
    subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps", "--offline"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
)
members = {p["name"]: p for p in meta["packages"]}
missing = [c for c in ORDER + ["ctmpc-lapack", "ctmpc"] if c not in members]
if missing:
    sys.exit(f"layering: workspace is missing {missing}")

errors = []
for name, pkg in members.items():
    for dep in pkg["dependencies"]:
        d = dep["name"]
        if d not in RANK and d != "ctmpc":
            continue
        kind = dep["kind"] or "normal"
        if name == "ctmpc":
            continue
        if d == "ctmpc":
            errors.append(f"{name} depends on the facade `ctmpc` ({kind})")
        elif d == "ctmpc-lapack":
            if name not in LAPACK_USERS:
                errors.append(f"{name} depends on ctmpc-lapack ({kind}); only ctmpc-metric may")
        elif name == "ctmpc-lapack":
            errors.append(f"ctmpc-lapack depends on {d} ({kind}); it must sit at the bottom")
        elif RANK[d] >= RANK[name]:
            side = "sideways" if RANK[d] == RANK[name] else "backwards"
            errors.append(f"{name} depends {side} on {d} ({kind}); allowed: {ORDER[:RANK[name]]}")

if errors:
    print("layering check FAILED:")
    for e in errors:
        print("  -", e)
    sys.exit(1)
print(f"layering check passed: {' -> '.join(ORDER)} (ctmpc-lapack under ctmpc-metric)")
