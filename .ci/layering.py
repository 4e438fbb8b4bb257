#!/usr/bin/env python3
"""Fail when a ctmpc crate depends sideways or backwards.

The layering is ctmpc-model -> ctmpc-metric -> ctmpc-geodesic -> ctmpc-mpc -> ctmpc-sim:
a crate may depend (normal, build or dev) only on crates to its left. ctmpc-lapack sits
below everything and only ctmpc-metric may depend on it directly. The facade `ctmpc` may
depend on all of them. Reads `cargo metadata`.

Inside ctmpc-sim the folders of `src/` follow the data's way, each importing only the ones
before it: scenario -> prepare -> run -> tally -> study -> report -> plot -> cli (the
binary `src/bin/` and `lib.rs` may use all). A file of a folder may name `crate::F` for a
folder F at or before its own, and of the crate root only the shared pieces in
SIM_ROOT_SHARED; anything else (a back-import, or a root re-export that hides which folder
a name comes from) fails. `python3 .ci/layering.py --self-test` checks that a back-import
injected into a copy of the sources fails (and that the copy without it passes).
"""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

SIM_FOLDERS = ["scenario", "prepare", "run", "tally", "study", "report", "plot", "cli"]
SIM_ROOT_SHARED = {"SimError", "nan_null", "error"}
SIM_SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "crates", "ctmpc-sim", "src")


def strip_comments(text):
    """The code of a Rust file without its `//` comments (doc comments included)."""
    return "\n".join(re.sub(r"//.*", "", line) for line in text.split("\n"))


def top_names(group):
    """The first segment of each path in a `{...}` use group (nested braces skipped)."""
    names, depth, token = [], 0, ""
    for ch in group:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == "," and depth == 0:
            names.append(token)
            token = ""
            continue
        if depth == 0 and ch not in "{}":
            token += ch
    names.append(token)
    out = []
    for n in names:
        n = n.strip()
        if n:
            out.append(re.split(r"::|\s", n)[0])
    return out


def root_names(code, in_folder_mod):
    """The crate-root names a file's code reaches: `crate::x`, `crate::{x, y::z}`, and
    `super::x` in a folder's `mod.rs` (whose parent is the root)."""
    found = []
    prefixes = [r"\bcrate::"] + ([r"\bsuper::"] if in_folder_mod else [])
    for prefix in prefixes:
        for m in re.finditer(prefix + r"\s*(\{|[A-Za-z_][A-Za-z0-9_]*)", code):
            line = code.count("\n", 0, m.start()) + 1
            if m.group(1) == "{":
                depth, i = 1, m.end()
                while i < len(code) and depth:
                    depth += {"{": 1, "}": -1}.get(code[i], 0)
                    i += 1
                found += [(line, n) for n in top_names(code[m.end() : i - 1])]
            else:
                found.append((line, m.group(1)))
    return found


def check_sim_folders(src):
    """The layering errors of the folders of ctmpc-sim's `src` (empty: it holds)."""
    rank = {f: i for i, f in enumerate(SIM_FOLDERS)}
    errors = []
    present = [f for f in SIM_FOLDERS if os.path.isdir(os.path.join(src, f))]
    if present != SIM_FOLDERS:
        errors.append(f"ctmpc-sim/src lacks the folders {sorted(set(SIM_FOLDERS) - set(present))}")
    for entry in sorted(os.listdir(src)):
        full = os.path.join(src, entry)
        if entry.endswith(".rs") and entry not in ("lib.rs", "error.rs"):
            errors.append(f"src/{entry} sits outside the folders; put it in one of {SIM_FOLDERS}")
        if os.path.isdir(full) and entry not in SIM_FOLDERS + ["bin"]:
            errors.append(f"src/{entry}/ is not a layer; add it to SIM_FOLDERS in its place or move it")
    for folder in present:
        for dirpath, _, files in os.walk(os.path.join(src, folder)):
            for name in sorted(files):
                if not name.endswith(".rs"):
                    continue
                path = os.path.join(dirpath, name)
                rel = os.path.relpath(path, src)
                in_folder_mod = rel == os.path.join(folder, "mod.rs")
                with open(path, encoding="utf-8") as f:
                    code = strip_comments(f.read())
                for line, n in root_names(code, in_folder_mod):
                    if n in rank:
                        if rank[n] > rank[folder]:
                            errors.append(
                                f"src/{rel}:{line} imports `{n}`, a later layer than `{folder}` "
                                f"(order: {' -> '.join(SIM_FOLDERS)}); move what it needs before `{folder}` or the code after `{n}`"
                            )
                    elif n not in SIM_ROOT_SHARED and n not in ("self", "super", "crate"):
                        errors.append(
                            f"src/{rel}:{line} uses `crate::{n}` from the crate root; import it through its folder "
                            f"(root names allowed: {sorted(SIM_ROOT_SHARED)})"
                        )
    return errors


def self_test():
    """The folder check fails on injected back-imports and passes on the clean copy."""
    with tempfile.TemporaryDirectory() as tmp:
        copy = os.path.join(tmp, "src")
        shutil.copytree(SIM_SRC, copy)
        clean = check_sim_folders(copy)
        if clean:
            sys.exit("layering self-test: the clean copy fails already:\n  - " + "\n  - ".join(clean))
        target = os.path.join(copy, "scenario", "validate.rs")
        with open(target, encoding="utf-8") as f:
            original = f.read()
        cases = [
            ("use crate::cli::CommonOptions;\n", "a later layer"),
            ("use crate::{report::metric_report, SimError as _E};\n", "a later layer"),
            ("fn _f() -> usize { crate::tally::StepTimes::EXACT }\n", "a later layer"),
            ("use crate::Prepared;\n", "from the crate root"),
        ]
        for injected, expected in cases:
            with open(target, "w", encoding="utf-8") as f:
                f.write(injected + original)
            errors = check_sim_folders(copy)
            if not any(expected in e for e in errors):
                sys.exit(f"layering self-test FAILED: `{injected.strip()}` in scenario/validate.rs was not caught (got {errors})")
        with open(target, "w", encoding="utf-8") as f:
            f.write("// use crate::cli::CommonOptions; (a comment is no import)\n" + original)
        if check_sim_folders(copy):
            sys.exit("layering self-test FAILED: a commented import was taken for one")
    print(f"layering self-test passed: {len(cases)} injected back-imports caught, the clean copy passes")


if "--self-test" in sys.argv[1:]:
    self_test()
    sys.exit(0)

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

errors += check_sim_folders(SIM_SRC)

if errors:
    print("layering check FAILED:")
    for e in errors:
        print("  -", e)
    sys.exit(1)
print(f"layering check passed: {' -> '.join(ORDER)} (ctmpc-lapack under ctmpc-metric)")
print(f"layering check passed inside ctmpc-sim: {' -> '.join(SIM_FOLDERS)}")
