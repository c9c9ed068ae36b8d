"""The ablation's measured runs read seed by seed: the seed-matched tests of each study's claims
(prints markdown; not a timed test).

In the ablation a seed fixes the same initial weights, data order and augmentation in every
row, so two rows' runs pair by seed (:func:`pipelines.ablation_table.paired`). The pipeline's
``ablation.md`` prints that reading for every run it makes; this script gives it for runs
already measured, from their per-seed Abs Rel as the results file records it (the tables
"Abs Rel of every run", four decimals), so no run needs training again.

Usage:
    python bench/studies/seed_matched.py [--results bench/results/ablation.md]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipelines.ablation import SEED_MATCHED
from pipelines.ablation_rows import STUDIES
from pipelines.ablation_table import REGIONS, Rows, claim_tests, paired, paired_table, per_seed_column

RESULTS = Path(__file__).resolve().parents[1] / "results" / "ablation.md"
FIRST_COLUMN = per_seed_column(REGIONS[0][0], 0).rsplit(" s", 1)[0] + " s"  # "sparse s": any first seed
HEADER = f"| row | {FIRST_COLUMN}"


def per_seed_tables(text: str, where: Path) -> list[Rows]:
    """Every "Abs Rel of every run" table of a results file, as :data:`~pipelines.ablation_table.Rows`
    (one entry per seed, in the table's column order; ``n/a`` cells left out)."""
    tables, lines = [], text.splitlines()
    for i, line in enumerate(lines):
        if not line.startswith(HEADER):
            continue
        cols = [c.strip() for c in line.strip("|").split("|")][1:]
        keys = [c.rsplit(" s", 1) for c in cols]
        if any(
            len(k) != 2 or k[0] not in dict(REGIONS) or not k[1].isdigit() or per_seed_column(k[0], int(k[1])) != c
            for k, c in zip(keys, cols)
        ):
            raise ValueError(f"{where}:{i + 1}: expected columns '<region> s<seed>', got {cols}")
        if i + 1 >= len(lines) or not set(lines[i + 1].replace("|", "")) <= {"-", " "}:
            raise ValueError(f"{where}:{i + 2}: expected the table's separator line under its header")
        seeds = sorted({int(s) for _, s in keys})
        rows: Rows = {}
        for j, row in enumerate(lines[i + 2 :], start=i + 3):
            if not row.startswith("|"):
                break
            cells = [c.strip() for c in row.strip("|").split("|")]
            if len(cells) != len(cols) + 1:
                raise ValueError(
                    f"{where}:{j}: expected {len(cols) + 1} cells (the row and its {len(cols)} runs), got {len(cells)}"
                )
            runs = [dict() for _ in seeds]
            for (region, seed), cell in zip(keys, cells[1:]):
                runs[seeds.index(int(seed))].setdefault(region, {})["abs_rel"] = None if cell == "n/a" else float(cell)
            rows[cells[0]] = runs
        tables.append(rows)
    if not tables:
        raise ValueError(f"{where}: no table of every run's Abs Rel (a line starting {HEADER!r})")
    return tables


def study_of(rows: Rows) -> str:
    """The study whose rows a table holds."""
    for name, study in STUDIES.items():
        if set(rows) == {r.name for r in study.rows}:
            return name
    raise ValueError(f"rows {sorted(rows)} are no study's ({', '.join(STUDIES)})")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=RESULTS)
    args = p.parse_args(argv)
    try:
        tables = [(study_of(rows), rows) for rows in per_seed_tables(args.results.read_text(), args.results)]
    except (OSError, ValueError) as e:
        print(f"seed_matched.py: error: {e}", file=sys.stderr)
        return 2
    print(SEED_MATCHED + "\n")
    for name, rows in tables:
        print(f"Study `{name}` ({len(next(iter(rows.values())))} seeds a row):\n")
        print(paired_table(claim_tests(rows, STUDIES[name].claims, test=paired)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
