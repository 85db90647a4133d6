"""The table of docs/results/identity from the JSON beside this file."""
import json
import pathlib

here = pathlib.Path(__file__).parent
geometries = [
    tuple(line.split()) for line in (here.parent / "geometries.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
]
print("| geometry | set | MOTA | IDF1 | CLEAR switches | GOSPA switches | coverage (own) | coverage (any) | "
      "mean d | d by quarter |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
causes = []
for g, kind in geometries:
    path = here / f"{g}-greedy.json"
    if not path.exists():
        continue
    p = json.loads(path.read_text())["policies"]["greedy"]
    quarters = " / ".join(f"{q:.3f}" for q in p["d_by_quarter"])
    print(f"| {g} | {kind} | {p['mota']:.3f} | {p['idf1']:.3f} | {p['identity']['switches']} | "
          f"{p['identity_switches']} | {p['coverage_own']:.3f} | {p['coverage_any']:.3f} | {p['mean_d']:.4f} | "
          f"{quarters} |")
    c = p["switch_causes"]
    total = max(1, sum(c.values()))
    causes.append(f"| {g} | {sum(c.values())} | " + " | ".join(
        f"{100 * c[k] / total:.0f} %" for k in ("restart", "false_declaration", "association", "merged", "other")) + " |")
print()
print("| geometry | CLEAR switches | restart | false declaration | association | merged | other |")
print("|---|---:|---:|---:|---:|---:|---:|")
print("\n".join(causes))
