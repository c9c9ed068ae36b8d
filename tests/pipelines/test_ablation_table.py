"""The ablation's tables, Welch tests and verdicts, on hand-made metrics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kitbase.metrics import METRIC_NAMES
from pipelines.ablation_curve import common_steps, curve_table, order_sentence, order_settles, read_curve, summary
from pipelines.ablation_rows import CLAIMS, ROW, ROWS, STUDIES, Study, run_name, train_options
from pipelines.ablation_table import (
    Claim,
    claim_tests,
    claims_table,
    metrics_table,
    paired,
    paired_table,
    per_seed_table,
    q_values,
    spread,
    values,
    welch,
)


def run(abs_rel: float, a1: float = 0.9, beyond: float | None = None) -> dict:
    metrics = {k: 0.0 for k in METRIC_NAMES} | {"abs_rel": abs_rel, "a1": a1}
    out = {"sparse": dict(metrics), "dense": dict(metrics)}
    out["beyond_lidar"] = dict(metrics) | {"abs_rel": beyond if beyond is not None else abs_rel}
    return out


ROWS_SEEN = {
    "good": [run(0.10, 0.95), run(0.12, 0.93), run(0.11, 0.94)],
    "bad": [run(0.20, 0.80), run(0.22, 0.82), run(0.21, 0.81)],  # clearly worse
    "same": [run(0.11, 0.90), run(0.13, 0.96), run(0.09, 0.92)],  # overlaps "good"
    "one": [run(0.05)],
}
BETTER = Claim("good beats bad", "good", "bad")


def test_values_and_sample_spread():
    v = values(ROWS_SEEN, "bad", "sparse", "abs_rel")
    assert v.tolist() == [0.20, 0.22, 0.21]
    assert spread(v) == pytest.approx(0.01)  # ddof 1 of 0.20, 0.21, 0.22
    assert math.isnan(spread(v[:1]))
    assert values({"x": [{"sparse": {"abs_rel": None}}]}, "x", "sparse", "abs_rel").size == 0


def test_welch_by_hand():
    t = welch(ROWS_SEEN, BETTER, "sparse")
    # Equal sample variances 1e-4 over 3 seeds each: se = sqrt(2e-4 / 3), df = 4 (Welch-Satterthwaite).
    se = math.sqrt(2e-4 / 3)
    assert t.improvement == pytest.approx(0.10) and t.t == pytest.approx(0.10 / se) and t.df == pytest.approx(4.0)
    from scipy import stats

    assert t.p == pytest.approx(2 * stats.t.sf(0.10 / se, 4.0))
    assert t.low == pytest.approx(0.10 - stats.t.ppf(0.975, 4.0) * se) and t.high == pytest.approx(
        0.10 + stats.t.ppf(0.975, 4.0) * se
    )
    assert t.verdict == "holds"
    # The same test the other way round is reversed; an overlap is undecided.
    assert welch(ROWS_SEEN, Claim("bad beats good", "bad", "good"), "sparse").verdict == "reversed"
    assert welch(ROWS_SEEN, Claim("good beats same", "good", "same"), "sparse").verdict == "undecided"
    # Higher is better for the delta thresholds: good's a1 0.94 against bad's 0.81.
    a1 = welch(ROWS_SEEN, BETTER, "sparse", "a1")
    assert a1.improvement == pytest.approx(0.13) and a1.t > 0 and a1.verdict == "holds"
    # Fewer than two seeds: no test.
    assert welch(ROWS_SEEN, Claim("one", "one", "bad"), "sparse") is None
    assert welch(ROWS_SEEN, Claim("missing", "good", "missing"), "sparse") is None


def test_seed_matched_test_by_hand():
    """Two rows that move together with the seed: Welch's cannot tell them apart, the per-seed
    differences (all 0.01 +- 0.001) can."""
    rows = {
        "lower": [run(v) for v in (0.110, 0.151, 0.089, 0.131)],
        "higher": [run(v) for v in (0.120, 0.160, 0.100, 0.140)],
    }
    claim = Claim("lower beats higher", "lower", "higher")
    diffs = np.array([0.010, 0.009, 0.011, 0.009])
    t = paired(rows, claim, "sparse")
    se = diffs.std(ddof=1) / 2
    from scipy import stats

    assert (
        (t.pairs, t.df) == (4, 3.0)
        and t.improvement == pytest.approx(diffs.mean())
        and t.t == pytest.approx(diffs.mean() / se)
    )
    assert t.p == pytest.approx(2 * stats.t.sf(diffs.mean() / se, 3)) and t.p < 1e-3 and t.verdict == "holds"
    assert t.low == pytest.approx(diffs.mean() - stats.t.ppf(0.975, 3) * se) and t.r > 0.99
    assert welch(rows, claim, "sparse").verdict == "undecided"  # the seeds' spread hides it from the unpaired test
    # Pairs are by seed: a seed one row lacks drops out; a single pair is no test.
    gap = {"lower": rows["lower"][:1] + [{"sparse": {"abs_rel": None}}] + rows["lower"][2:], "higher": rows["higher"]}
    assert paired(gap, claim, "sparse").pairs == 3
    assert paired({"lower": rows["lower"][:1], "higher": rows["higher"]}, claim, "sparse") is None
    # Every seed the same difference: nothing to test against, undecided.
    same = {"lower": [run(v) for v in (0.1, 0.2)], "higher": [run(v) for v in (0.2, 0.3)]}
    assert paired(same, claim, "sparse").verdict == "undecided"
    table = paired_table(claim_tests(rows, (claim,), test=paired))
    assert table.count("| holds |") == 3 and "| lower beats higher | sparse | 4 | +0.0098 [" in table


def test_q_values_are_benjamini_hochberg():
    found = claim_tests(ROWS_SEEN, (BETTER, Claim("good beats same", "good", "same")))
    assert len(found) == 6
    p = np.array([t.p for t in found])
    q = np.array(q_values(found))
    order = np.argsort(p)
    ranked = p[order] * len(p) / np.arange(1, len(p) + 1)
    expect = np.minimum.accumulate(ranked[::-1])[::-1].clip(max=1)
    assert q[order] == pytest.approx(expect)


def test_tables_render_every_row_and_claim():
    table = metrics_table(ROWS_SEEN, "sparse")
    assert "| bad | 3 | 0.2100 ± 0.0100 |" in table and len(table.splitlines()) == 2 + len(ROWS_SEEN)
    seeds = per_seed_table({k: v for k, v in ROWS_SEEN.items() if k != "one"}, [0, 1, 2])
    assert "| bad | 0.2000 | 0.2200 | 0.2100 | 0.2000 |" in seeds
    claims = claims_table(claim_tests(ROWS_SEEN, (BETTER, Claim("good beats same", "good", "same"))))
    assert claims.count("**holds**") == 3 and claims.count("**undecided**") == 3
    assert "| good beats bad | sparse | good 0.1100 | bad 0.2100 | +0.1000 [" in claims


def test_rows_and_claims_are_the_issue_s():
    assert [r.name for r in ROWS] == [
        "unsupervised",
        "supervised",
        "raw+lr",
        "annotated",
        "annotated+lr",
        "annotated+lr (released)",
        "audited+lr",
    ]
    # The released recipe reads the nearest-resized annotated cache; every other row its z-buffered source.
    assert ROW["annotated+lr (released)"].cache_key() == "annotated-nearest"
    assert {r.cache_key() for r in ROWS} == {"annotated-zbuffer", "annotated-nearest", "raw-zbuffer", "audited-zbuffer"}
    # --target-resize puts every row on one rule.
    assert {r.cache_key("nearest") for r in ROWS} == {"annotated-nearest", "raw-nearest", "audited-nearest"}
    assert all(c.better in ROW and c.worse in ROW for c in CLAIMS)
    assert run_name("annotated+lr (released)", 3) == "annotated+lr-released-seed3"


def test_the_density_study_differs_only_in_targets():
    study = STUDIES["density"]
    assert [r.source for r in study.rows] == ["raw", "audited", "filtered", "annotated"]
    assert {(r.mode, r.use_lr, r.recipe) for r in study.rows} == {("semi", True, "released")}
    assert {r.cache_key() for r in study.rows} == {f"{s}-nearest" for s in ("raw", "audited", "filtered", "annotated")}
    assert [(c.better, c.worse) for c in study.claims] == [
        ("audited+lr (released)", "raw+lr (released)"),
        ("annotated+lr (released)", "audited+lr (released)"),
        ("filtered+lr (released)", "raw+lr (released)"),
    ]
    assert train_options(study.rows[0], 1, 10, 5, target_resize="zbuffer")["target_resize"] == "zbuffer"
    with pytest.raises(ValueError, match="outside the study"):
        Study("x", study.rows[:1], study.claims, ())


def test_effect_size_is_cohens_d():
    rows = {
        "a": [{"sparse": {"abs_rel": v}} for v in (0.10, 0.12, 0.14)],
        "b": [{"sparse": {"abs_rel": v}} for v in (0.20, 0.24, 0.28)],
    }
    t = welch(rows, Claim("a beats b", "a", "b"), "sparse")
    # improvement 0.12; sample variances 0.0004 and 0.0016, pooled sd sqrt(0.001).
    assert t.d == pytest.approx(0.12 / np.sqrt(0.001))
    assert "| +3.79 |" in claims_table([t])


def test_learning_curve(tmp_path):
    def metrics(path, vals):
        path.write_text(
            "".join(
                json.dumps({"step": s, "total": 1.0}) + "\n" + json.dumps({"step": s, "val_abs_rel": v}) + "\n"
                for s, v in vals.items()
            )
        )
        return read_curve(path)

    curves = {
        "a": [
            metrics(tmp_path / "a0", {0: 1.0, 100: 0.30, 200: 0.20, 300: 0.18}),
            metrics(tmp_path / "a1", {0: 1.0, 100: 0.34, 200: 0.22, 300: 0.16}),
        ],
        "b": [metrics(tmp_path / "b0", {0: 1.0, 100: 0.25, 200: 0.24, 300: 0.23, 400: 0.2})],
    }
    assert common_steps(curves) == [0, 100, 200, 300]
    steps, mean, std = summary(curves)
    assert mean["a"].tolist() == pytest.approx([1.0, 0.32, 0.21, 0.17]) and std["a"][1] == pytest.approx(
        0.04 / math.sqrt(2)
    )
    assert math.isnan(std["b"][0])
    # b leads at step 100, a from 200 on.
    assert order_settles(curves) == 200
    assert order_sentence(curves) == "The row ahead stays the same from step 200 on."
    swapped = {"a": curves["a"], "b": [{0: 1.0, 100: 0.25, 200: 0.24, 300: 0.15}]}  # b ahead again at the last step
    assert (
        order_sentence(swapped)
        == "The row ahead changes up to the last validation (step 300): the order has not settled."
    )
    table = curve_table(curves)
    assert "| step | a (2 seeds) | b (1 seed) | ahead |" in table
    assert "| 100 | 0.3200 ± 0.0283 | 0.2500 | b |" in table  # one seed: its value, no spread
    (tmp_path / "none").write_text(json.dumps({"step": 0, "total": 1.0}) + "\n")
    with pytest.raises(ValueError, match="no validation line"):
        read_curve(tmp_path / "none")


def test_the_pipeline_table_reads_the_runs_and_prints_both_readings(tmp_path):
    """write_table on hand-made run files of the density study: the Welch section and the
    seed-matched one, whose raw-versus-audited row pairs the seeds as the files give them."""
    from pipelines.ablation import parse_args, write_table

    args = parse_args(["--out", str(tmp_path), "--study", "density", "--seeds", "0", "1", "2", "--curve-seeds"])
    study = STUDIES["density"]
    shift = {
        "raw+lr (released)": 0.0,
        "audited+lr (released)": 0.010,
        "filtered+lr (released)": 0.020,
        "annotated+lr (released)": 0.0,
    }
    results = []
    for seed, base in enumerate((0.15, 0.20, 0.17)):
        for row in study.rows:
            metrics, log = tmp_path / f"{row.name}-{seed}.json", tmp_path / f"{row.name}-{seed}.jsonl"
            value = base + shift[row.name] + (0.001 * seed if row.name == "audited+lr (released)" else 0.0)
            metrics.write_text(json.dumps({"mean": run(value)}))
            log.write_text(json.dumps({"step": 30, "val_abs_rel": value}) + "\n")
            results.append((row.name, seed, metrics, log))
    write_table(tmp_path, results, [], args)
    text = (tmp_path / "ablation.md").read_text()
    assert "## Density versus artifacts" in text and "## Seed-matched comparisons (a second reading)" in text
    seed_matched = text.split("## Seed-matched comparisons (a second reading)")[1]
    line = next(ln for ln in seed_matched.splitlines() if ln.startswith("| do artifacts hurt?") and "| sparse |" in ln)
    # Audited is 0.010, 0.011, 0.012 above raw seed by seed: Welch cannot tell (the seeds spread by 0.05), pairing can.
    assert "| 3 | -0.0110 [" in line and line.endswith("| reversed |")
    welch_line = next(
        ln
        for ln in text.split("## Seed-matched")[0].splitlines()
        if ln.startswith("| do artifacts hurt?") and "| sparse |" in ln
    )
    assert welch_line.endswith("**undecided** |")
    assert json.loads((tmp_path / "ablation.json").read_text())["seeds"] == [0, 1, 2]
