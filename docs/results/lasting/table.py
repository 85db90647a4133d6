"""The table of docs/results/lasting from the JSON beside this file."""
import json
import pathlib

here = pathlib.Path(__file__).parent
geometries = [
    tuple(line.split()) for line in (here.parent / "geometries.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
]
print("| geometry | set | setting | coverage (any) | coverage (own) | GOSPA | last/first quarter | "
      "declared (false) | restarts | object losses recovered | median recovery | switches | mean d |")
print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for g, kind in geometries:
    for setting in ("greedy", "paper_loop", "truth"):
        path = here / f"{g}-{setting}.json"
        if not path.exists():
            continue
        p = next(iter(json.loads(path.read_text())["policies"].values()))
        d = p["declarations"]
        print(f"| {g} | {kind} | {setting.replace('_', ' ')} | {p['coverage_any']:.3f} | {p['coverage_own']:.3f} | "
              f"{p['gospa']:.4f} | {p['gospa_growth']:.2f} | {p['declared_losses']} ({d['false_declarations']}) | "
              f"{p['reacquisitions']} | {p['object_losses_recovered']}/{p['object_losses']} | "
              f"{p['median_recovery_steps']:.0f} | {p['identity_switches']} | {p['mean_d']:.4f} |")
