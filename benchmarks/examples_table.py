"""Print the example-scenario table of docs/supervisors.md.

    python benchmarks/examples_table.py

Each file in examples/scenarios/ under every supervisor: contact / closest
pair [m] / switches / every follower in place at the end.
"""

from __future__ import annotations

from pathlib import Path

import formation as fm

HERE = Path(__file__).resolve().parents[1] / "examples" / "scenarios"
SUPERVISORS = ("proposed", "baseline", "vr-only")


def cell(s: dict) -> str:
    contact = "**contact**" if s["contact"] else "no"
    reached = "yes" if s["reached"] else "**no**"
    return f"{contact} / {s['min_distance_overall']:.2f} / {s['switches']} / {reached}"


def main() -> None:
    print("| file | " + " | ".join(SUPERVISORS) + " |")
    print("|---|" + "---|" * len(SUPERVISORS))
    for path in sorted(HERE.glob("*.toml")):
        sc = fm.load_scenario(path)
        cells = [cell(fm.simulate(sc, sup).summary) for sup in SUPERVISORS]
        print(f"| `{path.name}` | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
