"""The tables of docs/results/identity from the JSON beside this file."""
import json
import pathlib

here = pathlib.Path(__file__).parent
geometries = [
    tuple(line.split()) for line in (here.parent / "geometries.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
] + [(p.stem, "held out") for p in sorted((here / "held_out").glob("*.json"))]
RULES = ("global", "jpda", "truth")
CAUSES = ("restart", "false_declaration", "association", "merged", "other")


def load(g, rule):
    path = here / f"{g}-{rule}.json"
    return json.loads(path.read_text())["policies"]["greedy"] if path.exists() else None


print("| geometry | set | rule | MOTA | IDF1 | CLEAR switches | GOSPA switches | coverage (own) | "
      "coverage (any) | GOSPA | mean d | d by quarter |")
print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
for g, kind in geometries:
    for rule in RULES:
        p = load(g, rule)
        if p is None:
            continue
        quarters = " / ".join(f"{q:.3f}" for q in p["d_by_quarter"])
        print(f"| {g} | {kind} | {rule} | {p['mota']:.3f} | {p['idf1']:.3f} | {p['identity']['switches']} | "
              f"{p['identity_switches']} | {p['coverage_own']:.3f} | {p['coverage_any']:.3f} | {p['gospa']:.4f} | "
              f"{p['mean_d']:.4f} | {quarters} |")
print()
print("| geometry | rule | CLEAR switches | restart | false declaration | association | merged | other |")
print("|---|---|---:|---:|---:|---:|---:|---:|")
totals = {r: dict.fromkeys(("switches",) + CAUSES, 0) for r in RULES}
for g, kind in geometries:
    for rule in RULES[:2]:
        p = load(g, rule)
        if p is None:
            continue
        c = p["switch_causes"]
        n = sum(c.values())
        totals[rule]["switches"] += n
        for k in CAUSES:
            totals[rule][k] += c[k]
        print(f"| {g} | {rule} | {n} | " + " | ".join(str(c[k]) for k in CAUSES) + " |")
for rule in RULES[:2]:
    t = totals[rule]
    print(f"| all thirteen | {rule} | {t['switches']} | " + " | ".join(str(t[k]) for k in CAUSES) + " |")
