"""The engines harness over several seeds of one recipe: each seed's means and the spread.

    python scripts/engine_seeds.py NAME=DIR/results.json ... --out OUT.md

Each DIR is the output of scripts/loo_engines.py for one seed (the same engines in each);
writes the table of ramvo.experiment.engines.format_seeds to OUT.md (and prints it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ramvo.experiment.engines import format_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="NAME=RESULTS", help="a seed's name and its results.json")
    ap.add_argument("--out", type=Path, required=True, help="the markdown file to write")
    args = ap.parse_args()
    runs = {}
    for text in args.runs:
        name, _, path = text.partition("=")
        runs[name] = json.loads(Path(path).read_text())["rows"]
    table = format_seeds(runs)
    args.out.write_text(table)
    print(table)


if __name__ == "__main__":
    main()
