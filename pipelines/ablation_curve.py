"""The ablation's learning curve: held-out Abs Rel against training steps, per row, as a table and a
figure; the budget is read off it, the step after which the order of the rows stops changing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# curves: {row name: [ {step: val_abs_rel} per seed ]}
Curves = dict[str, list[dict[int, float]]]


def read_curve(metrics: Path) -> dict[int, float]:
    """``{step: held-out Abs Rel}`` from one run's ``metrics.jsonl``."""
    from semidepth.train.loop import read_metrics

    curve = {int(r["step"]): float(r["val_abs_rel"]) for r in read_metrics(metrics) if r.get("val_abs_rel") is not None}
    if not curve:
        raise ValueError(f"{metrics}: no validation line (was the run trained with --val-cache?)")
    return curve


def common_steps(curves: Curves) -> list[int]:
    """The steps every run of every row validated at."""
    sets = [set(c) for runs in curves.values() for c in runs]
    return sorted(set.intersection(*sets)) if sets else []


def summary(curves: Curves) -> tuple[list[int], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(steps, mean, std)``: per row, the mean and sample std over seeds at each common step."""
    steps = common_steps(curves)
    v = {name: np.array([[c[s] for s in steps] for c in runs], dtype=np.float64) for name, runs in curves.items()}
    mean = {name: a.mean(axis=0) for name, a in v.items()}
    std = {name: a.std(axis=0, ddof=1) if len(a) > 1 else np.full(len(steps), np.nan) for name, a in v.items()}
    return steps, mean, std


def order_settles(curves: Curves) -> int | None:
    """The first step from which the row with the lowest mean Abs Rel stays the same (None: no steps)."""
    steps, mean, _ = summary(curves)
    if not steps:
        return None
    names = list(mean)
    leader = [names[int(np.argmin([mean[n][i] for n in names]))] for i in range(len(steps))]
    settle = len(steps) - 1
    while settle > 0 and leader[settle - 1] == leader[-1]:
        settle -= 1
    return steps[settle]


def _seeds(n: int) -> str:
    return f"{n} seed{'s' if n != 1 else ''}"


def order_sentence(curves: Curves) -> str:
    """Where the row ahead settles (:func:`order_settles`), or that it has not by the last step."""
    settle, last = order_settles(curves), common_steps(curves)[-1]
    if settle < last:
        return f"The row ahead stays the same from step {settle} on."
    return f"The row ahead changes up to the last validation (step {last}): the order has not settled."


def curve_table(curves: Curves) -> str:
    """Markdown: step | each row's mean ± std (n seeds; one seed: its value) | the row ahead."""
    steps, mean, std = summary(curves)
    names = list(curves)
    seeds = {n: len(curves[n]) for n in names}
    columns = " | ".join(f"{n} ({_seeds(seeds[n])})" for n in names)
    head = f"| step | {columns} | ahead |\n|---|" + "---|" * (len(names) + 1) + "\n"
    body = ""
    for i, s in enumerate(steps):
        cells = [f"{mean[n][i]:.4f} ± {std[n][i]:.4f}" if seeds[n] > 1 else f"{mean[n][i]:.4f}" for n in names]
        ahead = names[int(np.argmin([mean[n][i] for n in names]))]
        body += f"| {s} | " + " | ".join(cells) + f" | {ahead} |\n"
    return head + body


def curve_figure(curves: Curves, out: Path, budget: int) -> Path:
    """The curves (mean ± std over seeds per row) as a PNG; ``budget``: the ablation's steps, drawn as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, mean, std = summary(curves)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name in curves:
        ax.plot(steps, mean[name], "o-", ms=3, label=f"{name} ({_seeds(len(curves[name]))})")
        if len(curves[name]) > 1:
            ax.fill_between(steps, mean[name] - std[name], mean[name] + std[name], alpha=0.2)
    ax.axvline(budget, ls="--", c="0.4", lw=1, label=f"ablation budget: {budget} steps")
    ax.set(xlabel="training step", ylabel="held-out Abs Rel (annotated maps, Garg crop)", title="learning curve")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
