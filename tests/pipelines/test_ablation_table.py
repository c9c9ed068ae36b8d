"""The ablation's tables and the verdicts on the paper's claims, on hand-made metrics."""

from __future__ import annotations

import math

import pytest

from kittiprep.metrics import METRIC_NAMES
from pipelines.ablation_table import claims_table, metrics_table, per_seed_table, spread, values, verdict


def run(abs_rel: float, a1: float = 0.9, beyond: float | None = None) -> dict:
    metrics = {k: 0.0 for k in METRIC_NAMES} | {"abs_rel": abs_rel, "a1": a1}
    out = {"sparse": dict(metrics), "dense": dict(metrics)}
    out["beyond_lidar"] = dict(metrics) | {"abs_rel": beyond if beyond is not None else abs_rel}
    return out


ROWS = {
    "annotated+lr": [run(0.10, 0.95), run(0.12, 0.93)],
    "raw+lr": [run(0.20, 0.80), run(0.22, 0.82)],        # clearly worse
    "annotated": [run(0.11, 0.90), run(0.13, 0.96)],     # overlaps annotated+lr
    "unsupervised": [run(0.05), run(0.07)],              # clearly better: the claim is reversed
    "supervised": [run(0.11, beyond=0.50), run(0.13, beyond=0.60)],
}


def test_values_and_sample_spread():
    v = values(ROWS, "raw+lr", "sparse", "abs_rel")
    assert v.tolist() == [0.20, 0.22]
    assert spread(v) == pytest.approx(0.01 * math.sqrt(2))  # ddof 1: |a - b| / sqrt(2)
    assert math.isnan(spread(v[:1]))
    assert values({"x": [{"sparse": {"abs_rel": None}}]}, "x", "sparse", "abs_rel").size == 0


def test_verdicts():
    word, improvement, t = verdict(ROWS, "annotated+lr", "raw+lr", "sparse")
    assert word == "holds" and improvement == pytest.approx(0.10)
    # Welch: each sample variance is 0.0002 over 2 seeds.
    assert t == pytest.approx(0.10 / math.sqrt(0.0002 / 2 + 0.0002 / 2))
    assert verdict(ROWS, "annotated+lr", "annotated", "sparse")[0] == "within noise"
    word, improvement, _ = verdict(ROWS, "annotated+lr", "unsupervised", "dense")
    assert word == "reversed" and improvement == pytest.approx(-0.05)
    # Higher is better for the delta thresholds.
    word, improvement, _ = verdict(ROWS, "annotated+lr", "raw+lr", "sparse", "a1")
    assert word == "holds" and improvement == pytest.approx(0.13)
    assert verdict(ROWS, "annotated+lr", "annotated", "sparse", "a1")[0] == "within noise"
    assert verdict(ROWS, "annotated+lr", "supervised", "beyond_lidar")[0] == "holds"
    assert verdict(ROWS, "annotated+lr", "missing", "sparse")[0] == "n/a"


def test_tables_render_every_configuration_and_claim():
    table = metrics_table(ROWS, "sparse")
    assert "| raw+lr | 2 | 0.2100 ± 0.0141 |" in table and len(table.splitlines()) == 2 + len(ROWS)
    seeds = per_seed_table(ROWS, [0, 1])
    assert "| supervised | 0.1100 | 0.1300 | 0.1100 | 0.1300 | 0.5000 | 0.6000 |" in seeds
    claims = claims_table(ROWS)
    assert claims.count("| holds |") == 3 + 1  # raw+lr in 3 regions, supervised beyond the LiDAR
    assert claims.count("| reversed |") == 3 and claims.count("| within noise |") == 3 + 2


def test_write_table_reads_the_runs(tmp_path):
    import argparse
    import json

    from pipelines.ablation import write_table

    results = []
    for name, runs in ROWS.items():
        for seed, metrics in enumerate(runs):
            path = tmp_path / f"{name}-seed{seed}.json"
            path.write_text(json.dumps({"mean": metrics}))
            results.append((name, seed, path))
    args = argparse.Namespace(train_drives=3, frames=40, test_drives=2, test_frames=16, height=128, width=256, batch=4, steps=400,
                              seeds=[0, 1])
    write_table(tmp_path, results, args)
    text = (tmp_path / "ablation.md").read_text()
    assert "400 steps per run, seeds [0, 1]" in text and "| raw+lr | 2 | 0.2100 ± 0.0141 |" in text
    assert text.count("| holds |") == 4 and "Abs Rel of every run" in text
