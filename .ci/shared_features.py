#!/usr/bin/env python3
"""CI builds three graphs in one profile with one set of flags: the tests
(`cargo test`), the lean library (`cargo test --no-default-features`) and the
Python package (maturin). A dependency they share is built once only while
its features agree in all three; one that differs is built again, with every
crate above it (a differing `bitflags` rebuilds the whole GPU stack). This
checks that they agree, naming each package and feature that does not
(the fix: name the feature in Cargo.toml's or python/Cargo.toml's
dependencies, as the comments there do).

    python3 .ci/shared_features.py
"""

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
TREE = "cargo tree --locked -e normal,{extra}build --prefix none --target {target} --format {{p}}|{{f}}"


def features(args, dev=True):
    target = subprocess.run(
        ["rustc", "-vV"], capture_output=True, text=True, check=True
    ).stdout.split("host: ")[1].split()[0]
    cmd = TREE.format(extra="dev," if dev else "", target=target).split() + args
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT).stdout
    graph = {}
    for line in out.splitlines():
        line = line.replace(" (*)", "")
        if "|" not in line:
            continue
        package, feats = line.split("|", 1)
        package = " ".join(package.split()[:2])
        graph[package] = set(f for f in feats.split(",") if f)
    return graph


def main():
    full = features([])
    others = {
        "the lean library": features(["--no-default-features"]),
        "the Python package": features(["-p", "activesense-python", "--features", "pyo3/extension-module"], dev=False),
    }
    bad = []
    for name, graph in others.items():
        for package in sorted(set(full) & set(graph)):
            if name == "the lean library" and package.startswith("activesense "):
                continue  # the root itself: its features are the point of the lean build
            if full[package] != graph[package]:
                bad.append(
                    f"{package}: the tests' build has {sorted(full[package] - graph[package])} more, "
                    f"{name}'s {sorted(graph[package] - full[package])} more"
                )
    for b in bad:
        print(b)
    if bad:
        print(f"{len(bad)} shared dependencies would be built twice; see this script's docstring")
        return 1
    print(f"shared features: the tests', the lean library's and the Python package's builds agree on {len(full)} packages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
