"""``report.md`` of a pipeline run: the audit summary, the evaluation table, pictures.

The learning evidence of a training run is two figures: :func:`heldout_figure` (for
held-out frames, side by side: the input, the predicted depth, the dense truth and the
error map) and :func:`learning_curves` (the training loss and the held-out Abs Rel of
validation during training, ``semidepth train --val-cache``, over the run).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kitbase.atomic import write_text_atomic
from kitbase.metrics import METRIC_NAMES
from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M


def metrics_table(rows: dict[str, dict], paper: dict | None = None) -> str:
    """Markdown table in the paper's column order."""
    head = "| | " + " | ".join(METRIC_NAMES) + " |\n|---|" + "---|" * len(METRIC_NAMES) + "\n"
    body = "".join(f"| {label} | " + " | ".join(f"{m[k]:.4f}" if m.get(k) is not None else "n/a" for k in METRIC_NAMES) + " |\n"
                   for label, m in rows.items())
    if paper:
        body += "| paper | " + " | ".join(f"{paper[k]:.3f}" for k in METRIC_NAMES) + " |\n"
    return head + body


def write_report(path: Path, title: str, sections: list[tuple[str, str]]) -> None:
    """Write ``report.md``: a title and (heading, markdown) sections."""
    text = f"# {title}\n\n" + "".join(f"## {h}\n\n{body.rstrip()}\n\n" for h, body in sections)
    write_text_atomic(path, text)


def audit_section(report_dir: Path) -> str:
    summary = (report_dir / "summary.txt").read_text()
    doc = json.loads((report_dir / "report.json").read_text())
    overlays = sorted((report_dir / "figures").glob("overlay_*_cam2.png"))
    lines = ["Raw LiDAR against the annotated maps (`kittiprep audit-occlusions`):", "", "```", summary.rstrip(), "```", ""]
    if overlays:
        lines.append(f"![LiDAR overlay with occlusion artifacts (magenta)]({overlays[0].relative_to(report_dir.parent.parent)})")
    plot = report_dir / "figures" / "artifacts_by_distance.png"
    if plot.exists():
        lines.append(f"![artifacts by distance]({plot.relative_to(report_dir.parent.parent)})")
    lines.append(f"\n{len(doc['entries'])} frame-camera comparisons.")
    return "\n".join(lines)


def mean_of(rows: list[dict], key: str) -> dict:
    vals = {k: [r[key][k] for r in rows if key in r and r[key].get(k) is not None] for k in METRIC_NAMES}
    return {k: (float(np.mean(v)) if v else None) for k, v in vals.items()}


def _inverse(depth: np.ndarray) -> np.ndarray:
    """1 / depth where depth > 0, else 0."""
    return np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0)


def heldout_figure(model: Path, frames: list[tuple[str, Path, Path]], out: Path, height: int, width: int,
                   max_depth: float = MAX_DEPTH_M, error_max: float = 0.5) -> tuple[Path, list[float]]:
    """Held-out frames side by side: input | predicted depth | dense truth | error map.

    Depth is drawn as inverse depth (near = bright, magma), prediction and truth of a row on
    one scale (0 to the 95th percentile of the truth's inverse depth); the error map is the
    relative error ``|pred - truth| / truth`` (0 to ``error_max``, inferno), grey where the
    truth has no depth (sky). Each row is titled with its frame's Abs Rel against the dense
    truth over the whole image (the evaluation's ``dense`` row: no crop, truth in (1e-3, 80] m).

    Args:
        model: ``depth_net.pt``.
        frames: ``(name, left image, dense truth PNG)`` per row.
        out: the PNG to write.
        height, width: the network's input size.

    Returns:
        ``(out, per-frame Abs Rel)``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kittiprep.io.images import read_depth_png, read_rgb
    from semidepth.evaluation.inference import load_inference_model
    from semidepth.evaluation.evaluate import EvalSettings, evaluate_image
    from semidepth.evaluation.inference import depth_from_inverse, predict_with

    net = load_inference_model(model, height, width)
    settings = EvalSettings(crop="none", max_depth=max_depth)
    fig, axes = plt.subplots(len(frames), 4, figsize=(16, 1.35 * len(frames) + 0.6), squeeze=False)
    errors = []
    for row, (name, image, truth_path) in zip(axes, frames):
        rgb = read_rgb(image)
        truth = read_depth_png(truth_path, (rgb.shape[1], rgb.shape[0]))
        pred = depth_from_inverse(predict_with(net, rgb), MIN_DEPTH_M, max_depth)
        valid = (truth > MIN_DEPTH_M) & (truth < max_depth)
        abs_rel = evaluate_image(pred, truth, settings).abs_rel
        errors.append(abs_rel)
        top = max(float(np.percentile(_inverse(truth)[valid], 95)) if valid.any() else 1.0, 1e-6)
        rel = np.ma.masked_where(~valid, np.abs(pred - truth) / np.maximum(truth, 1e-6))
        cmap = plt.get_cmap("inferno").with_extremes(bad="0.6")
        panels = [(rgb, {}), (_inverse(pred), dict(cmap="magma", vmin=0, vmax=top)),
                  (_inverse(truth), dict(cmap="magma", vmin=0, vmax=top)), (rel, dict(cmap=cmap, vmin=0, vmax=error_max))]
        for ax, (img, style) in zip(row, panels):
            shown = ax.imshow(img, **style)
            ax.set_xticks([])
            ax.set_yticks([])
        row[0].set_ylabel(name.split()[-1], rotation=0, labelpad=18)
        row[3].text(0.02, 0.95, f"Abs Rel {abs_rel:.3f}", transform=row[3].transAxes, fontsize=8, va="top",
                    bbox=dict(facecolor="white", alpha=0.8, lw=0, pad=1.5))
    for ax, title in zip(axes[0], ("input (left image)", "predicted depth (1/m)", "dense truth (1/m)",
                                   f"|pred - truth| / truth (0-{error_max:g}; grey: none)")):
        ax.set_title(title, fontsize=10, loc="left")
    fig.colorbar(shown, ax=axes[:, 3].tolist(), fraction=0.03, pad=0.01)
    fig.savefig(out, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return out, errors


def learning_curves(metrics: Path, out: Path, final: float | None = None, target: float | None = None) -> Path:
    """Training loss per step and held-out Abs Rel per validation, over the run.

    Args:
        metrics: the run's ``metrics.jsonl`` (step lines with ``total``, validation lines
            with ``val_abs_rel``).
        out: the PNG to write.
        final: the evaluation's Abs Rel against the dense truth at the end, drawn as a point.
        target: a target Abs Rel, drawn as a line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semidepth.train.logging import read_metrics

    records = read_metrics(metrics)
    train = np.array([(r["step"], r["total"]) for r in records if "total" in r], dtype=float).reshape(-1, 2)
    val = np.array([(r["step"], r["val_abs_rel"]) for r in records if r.get("val_abs_rel") is not None],
                   dtype=float).reshape(-1, 2)
    if not len(train):
        raise ValueError(f"{metrics}: no training step recorded")
    fig, (ax_loss, ax_val) = plt.subplots(1, 2, figsize=(12, 3.6))
    ax_loss.plot(train[:, 0], train[:, 1], lw=0.6, alpha=0.45, label="per step")
    k = max(1, len(train) // 20)
    if len(train) >= k:
        smooth = np.convolve(train[:, 1], np.ones(k) / k, mode="valid")
        ax_loss.plot(train[k - 1 :, 0], smooth, lw=1.8, label=f"mean of {k} steps")
    ax_loss.set(xlabel="step", ylabel="total loss", title="training loss", yscale="log")
    ax_loss.legend(fontsize=8)
    if len(val):
        ax_val.plot(val[:, 0], val[:, 1], "o-", label="validation during training (held-out annotated maps)")
    if final is not None:
        ax_val.plot([train[-1, 0]], [final], "s", ms=8, label=f"evaluation vs dense truth: {final:.3f}")
    if target is not None:
        ax_val.axhline(target, ls="--", c="0.4", lw=1, label=f"target {target:g}")
    ax_val.set(xlabel="step", ylabel="Abs Rel", title="held-out Abs Rel")
    ax_val.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def training_section(config: dict, train_name: str, train_frames: int, test_name: str, test_frames: int, metrics: Path) -> str:
    """What a run trained, from its ``config.json`` and ``metrics.jsonl``: data, network, recipe and
    every ingredient, schedule, and where its time went."""
    from semidepth.losses.recipes import INGREDIENTS
    from semidepth.train.logging import read_metrics

    records = read_metrics(metrics)
    steps = [r for r in records if "total" in r]
    val = [r for r in records if "val_seconds" in r]
    train_s, val_s = sum(r["seconds"] for r in steps), sum(r["val_seconds"] for r in val)
    milestones = ", ".join(f"{m:.0%}" for m in config["lr_milestones"])
    ingredients = ", ".join(f"{k} `{config[k]}`" for k in INGREDIENTS)
    return "\n".join([
        "synth -> project -> audit-occlusions -> cache (audited targets: the projected maps minus the audit's 'farther' "
        "pixels) -> train (scoring the held-out drive as it goes) -> evaluate.",
        "",
        f"- Data: synthetic drive {train_name} ({train_frames} frames; training: the frames with annotated maps) and "
        f"{test_name} ({test_frames} frames, held out: validation and evaluation only).",
        f"- Network: {config['encoder']} encoder at {config['height']}x{config['width']}, batch {config['batch_size']}, "
        f"{len(steps)} steps, seed {config['seed']}, mode `{config['mode']}`"
        + ("" if config["use_lr"] else ", no left-right term") + ".",
        f"- Recipe `{config['recipe']}`: {ingredients}.",
        f"- Adam {tuple(config['betas'])}, learning rate {config['lr']:g}, x{config['lr_gamma']:g} at {milestones} of the steps.",
        f"- Time: training {train_s:.0f} s ({train_s / max(len(steps), 1):.2f} s/step), validation {val_s:.1f} s "
        f"({len(val)} times). A CPU demo: the figures show learning on a small world, not the paper's accuracy.",
    ])


def target_line(abs_rel: float, target: float) -> str:
    """The demo's figure against its target, said plainly."""
    verdict = "met" if abs_rel <= target else "**not met**"
    return (f"Held-out Abs Rel against the dense truth (whole image, 80 m cap): **{abs_rel:.3f}**; target <= {target:g}: "
            f"{verdict}.")


def validation_table(metrics: Path) -> str:
    """Markdown table of the validation lines of a ``metrics.jsonl``: step, Abs Rel, RMSE, delta1."""
    from semidepth.train.logging import read_metrics

    rows = [r for r in read_metrics(metrics) if "val_abs_rel" in r]
    if not rows:
        return "(no validation during training)"

    def cell(value) -> str:
        return "n/a" if value is None else f"{value:.4f}"

    head = "| step | held-out Abs Rel | RMSE (m) | delta1 |\n|---:|---:|---:|---:|\n"
    return head + "".join(f"| {r['step']} | {cell(r.get('val_abs_rel'))} | {cell(r.get('val_rmse'))} | {cell(r.get('val_a1'))} |\n"
                          for r in rows)
