"""Every repository path a code comment names exists.

Comments (`//`, `//!`, `///` in Rust and WGSL; `#` in Python, TOML and shell)
that name a path under one of the repository's top folders (`src/`,
`shaders/`, `tests/`, `docs/`, ...) must name a file or folder that exists,
relative to the repository root or to the commenting file's folder. A path
with a glob (`*`, `{`) is a pattern, not a name, and is skipped.

`python3 .ci/paths.py` checks the tree; `--self-test` first checks that a
comment naming a missing path fails and one naming this file passes.
"""
import pathlib
import re
import sys
import tempfile

ROOTS = ("src", "shaders", "tests", "docs", "benches", "python", "examples", "scenarios", ".ci")
PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(re.escape(r) for r in ROOTS) + r")/[\w./-]*\w)")
COMMENT = {".rs": "//", ".wgsl": "//", ".py": "#", ".pyi": "#", ".toml": "#", ".sh": "#"}
SKIP = {"target", "venv", ".git", "node_modules", "shared"}


def comment(line, marker):
    """The comment part of `line` (the text after its first `marker`), or None."""
    at = line.find(marker)
    return None if at < 0 else line[at + len(marker):]


def missing(root):
    """(file, line, path) for every path a comment names that does not exist."""
    out = []
    for f in sorted(root.rglob("*")):
        marker = COMMENT.get(f.suffix)
        if marker is None or not f.is_file() or SKIP & set(f.relative_to(root).parts):
            continue
        for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            text = comment(line, marker)
            if text is None:
                continue
            for p in PATH.findall(text):
                p = p.rstrip(".")
                if any(c in p for c in "*{"):
                    continue
                if not ((root / p).exists() or (f.parent / p).exists()):
                    out.append((f.relative_to(root), n, p))
    return out


def self_test():
    with tempfile.TemporaryDirectory() as d:
        root = pathlib.Path(d)
        (root / "src").mkdir()
        (root / "src" / "a.rs").write_text("// see src/a.rs and src/gone.rs\nlet x = \"src/not_a_comment.rs\";\n")
        got = missing(root)
        assert got == [(pathlib.Path("src/a.rs"), 1, "src/gone.rs")], got


def main():
    if "--self-test" in sys.argv:
        self_test()
    root = pathlib.Path(__file__).resolve().parent.parent
    bad = missing(root)
    for f, n, p in bad:
        print(f"{f}:{n}: names {p}, which does not exist")
    if bad:
        sys.exit(1)
    print("paths: every path a comment names exists")


if __name__ == "__main__":
    main()
