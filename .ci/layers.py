#!/usr/bin/env python3
"""The layering rule of docs/ARCHITECTURE.md, checked: no library file names
a room above its own, and rooms of one rank (the two applications) do not
name each other. A room is a top-level module of `src/`; comments and
`#[cfg(test)]` modules are not read (a unit test is a user of its room, and
may drive it through a backend).

    python3 .ci/layers.py        # exits 1 and names each offending line
"""

import pathlib
import re
import sys

# Lowest first. A room may name rooms of a lower rank only.
RANKS = [
    ["error"],
    ["output", "progress", "stats"],
    ["scenario"],
    ["generate"],
    ["model"],
    ["placement"],
    ["tracking", "tactile"],
    ["backend"],
    ["engine"],
    ["bench", "plot"],
]
RANK = {room: k for k, rooms in enumerate(RANKS) for room in rooms}
ROOT = pathlib.Path(__file__).resolve().parents[1] / "src"


def library_code(text):
    """The file without comments and without its `#[cfg(test)]` items."""
    text = re.sub(r"//[^\n]*", "", text)
    out, depth, skipping = [], 0, False
    lines = text.split("\n")
    k = 0
    while k < len(lines):
        line = lines[k]
        if not skipping and line.strip() == "#[cfg(test)]":
            skipping, depth, opened = True, 0, False
            k += 1
            continue
        if skipping:
            depth += line.count("{") - line.count("}")
            opened = opened or "{" in line
            if (opened and depth <= 0) or (not opened and line.rstrip().endswith(";")):
                skipping = False
            out.append("")
        else:
            out.append(line)
        k += 1
    return out


def root_reexports():
    """`Name -> room` for the names lib.rs re-exports (`crate::Engine` is `engine`)."""
    names = {}
    for m in re.finditer(r"pub use (\w+)::([^;]*);", (ROOT / "lib.rs").read_text()):
        for name in re.findall(r"\b([A-Z]\w*)\b", m.group(2)):
            names[name] = m.group(1)
    return names


def main():
    bad = []
    reexported = root_reexports()
    for path in sorted(ROOT.rglob("*.rs")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "bin" or rel.name == "lib.rs":
            continue
        room = rel.parts[0].removesuffix(".rs")
        if room not in RANK:
            bad.append(f"src/{rel}: room `{room}` has no rank in .ci/layers.py (add it to RANKS)")
            continue
        for n, line in enumerate(library_code(path.read_text()), 1):
            for m in re.finditer(r"\bcrate::(\w+)", line):
                other = reexported.get(m.group(1), m.group(1))
                if other == room or other not in RANK:
                    continue  # its own room, or std-like names (`crate::Result` of error)
                if RANK[other] >= RANK[room]:
                    why = "a sibling" if RANK[other] == RANK[room] else "a room above it"
                    bad.append(f"src/{rel}:{n}: `{room}` names `{other}`, {why}: {line.strip()}")
    for b in bad:
        print(b)
    if bad:
        print(f"{len(bad)} layering violation(s); the rule is in docs/ARCHITECTURE.md")
        return 1
    print(f"layers: {sum(1 for _ in ROOT.rglob('*.rs'))} files, no room names one above it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
