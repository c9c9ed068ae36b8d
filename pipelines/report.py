"""The pieces of a pipeline's ``report.md``: markdown tables and sections, and the figures of
held-out frames and of learning."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kitbase.atomic import write_bytes_atomic, write_text_atomic
from kitbase.metrics import METRIC_NAMES
from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M
from semidepth.evaluation.pictures import coloured as _coloured
from semidepth.evaluation.pictures import inverse as _inverse
from semidepth.evaluation.pictures import label as _label


def metrics_table(rows: dict[str, dict], paper: dict | None = None) -> str:
    """Markdown table in the paper's column order."""
    head = "| | " + " | ".join(METRIC_NAMES) + " |\n|---|" + "---|" * len(METRIC_NAMES) + "\n"
    body = "".join(
        f"| {label} | " + " | ".join(f"{m[k]:.4f}" if m.get(k) is not None else "n/a" for k in METRIC_NAMES) + " |\n"
        for label, m in rows.items()
    )
    if paper:
        body += "| paper | " + " | ".join(f"{paper[k]:.3f}" for k in METRIC_NAMES) + " |\n"
    return head + body


def write_report(path: Path, title: str, sections: list[tuple[str, str]]) -> None:
    """Write ``report.md``: a title and (heading, markdown) sections."""
    text = f"# {title}\n\n" + "".join(f"## {h}\n\n{body.rstrip()}\n\n" for h, body in sections)
    write_text_atomic(path, text)


def audit_section(report_dir: Path) -> str:
    from kittiprep.io.layout import AUDIT_DISTANCE_FIGURE, AUDIT_FIGURES, AUDIT_REPORT, AUDIT_SUMMARY, audit_overlay

    summary = (report_dir / AUDIT_SUMMARY).read_text()
    doc = json.loads((report_dir / AUDIT_REPORT).read_text())
    overlays = sorted((report_dir / AUDIT_FIGURES).glob(audit_overlay("*", 2)))
    head = "Raw LiDAR against the annotated maps (`kittiprep audit-occlusions`):"
    lines = [head, "", f"```\n{summary.rstrip()}\n```", ""]
    top = report_dir.parent.parent
    if overlays:
        lines.append(f"![LiDAR overlay with occlusion artifacts (magenta)]({overlays[0].relative_to(top)})")
    plot = report_dir / AUDIT_FIGURES / AUDIT_DISTANCE_FIGURE
    if plot.exists():
        lines.append(f"![artifacts by distance]({plot.relative_to(top)})")
    lines.append(f"\n{len(doc['entries'])} frame-camera comparisons.")
    return "\n".join(lines)


def _heldout_frame(net, image: Path, truth_path: Path, settings) -> tuple:
    """``(rgb, truth, predicted depth, truth's valid pixels, top, Abs Rel)`` at the image's size; ``top``: the
    colour scale's, the 95th percentile of the truth's inverse depth."""
    from kittiprep.io.images import read_depth_png, read_rgb
    from semidepth.evaluation.inference import depth_from_inverse, predict_with
    from semidepth.evaluation.protocol import evaluate_image

    rgb = read_rgb(image)
    truth = read_depth_png(truth_path, (rgb.shape[1], rgb.shape[0]))
    pred = depth_from_inverse(predict_with(net, rgb), MIN_DEPTH_M, MAX_DEPTH_M)
    valid = (truth > MIN_DEPTH_M) & (truth < MAX_DEPTH_M)
    top = max(float(np.percentile(_inverse(truth)[valid], 95)) if valid.any() else 1.0, 1e-6)
    return rgb, truth, pred, valid, top, evaluate_image(pred, truth, settings).abs_rel


Shown = list[tuple[str, Path, Path]]  # held-out frames: (name, left image, truth PNG)
ERROR_MAX = 0.5  # the top of the relative error's colour scale
HELDOUT_TITLES = (
    "input (left image)",
    "predicted depth (1/m)",
    "dense truth (1/m)",
    f"|pred - truth| / truth (0-{ERROR_MAX:g}; grey: none)",
)


def heldout_figure(model: Path, frames: Shown, out: Path, height: int, width: int) -> tuple[Path, list[float]]:
    """Held-out frames, one row each: input | predicted depth | dense truth (inverse depth, one scale per
    row) | ``|pred - truth| / truth``, with the Abs Rel over the whole image; ``frames``: ``(name, left
    image, dense truth PNG)``; ``height``, ``width``: the network's input. Returns ``(out, per-frame Abs Rel)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semidepth.evaluation.inference import load_inference_model
    from semidepth.evaluation.protocol import EvalSettings

    net = load_inference_model(model, height, width)
    settings = EvalSettings(crop="none", max_depth=MAX_DEPTH_M)
    fig, axes = plt.subplots(len(frames), 4, figsize=(16, 1.35 * len(frames) + 0.6), squeeze=False)
    error = dict(cmap=plt.get_cmap("inferno").with_extremes(bad="0.6"), vmin=0, vmax=ERROR_MAX)
    box = dict(facecolor="white", alpha=0.8, lw=0, pad=1.5)
    errors = []
    for row, (name, image, truth_path) in zip(axes, frames):
        rgb, truth, pred, valid, top, abs_rel = _heldout_frame(net, image, truth_path, settings)
        errors.append(abs_rel)
        rel = np.ma.masked_where(~valid, np.abs(pred - truth) / np.maximum(truth, 1e-6))
        depth = dict(cmap="magma", vmin=0, vmax=top)
        panels = [(rgb, {}), (_inverse(pred), depth), (_inverse(truth), depth), (rel, error)]
        for ax, (img, style) in zip(row, panels):
            shown = ax.imshow(img, **style)
            ax.set(xticks=[], yticks=[])
        row[0].set_ylabel(name.split()[-1], rotation=0, labelpad=18)
        row[3].text(0.02, 0.95, f"Abs Rel {abs_rel:.3f}", transform=row[3].transAxes, fontsize=8, va="top", bbox=box)
    for ax, title in zip(axes[0], HELDOUT_TITLES):
        ax.set_title(title, fontsize=10, loc="left")
    fig.colorbar(shown, ax=axes[:, 3].tolist(), fraction=0.03, pad=0.01)
    fig.savefig(out, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return out, errors


POINT_SIZE = 3  # sparse truth drawn as squares of this side (the nearest point wins), to be seen at the frame's size


def heldout_pictures(model: Path, frames: Shown, out_dir: Path, height: int, width: int) -> list[tuple[Path, float]]:
    """Held-out real frames, one PNG each at the frame's size (``out_dir/heldout_<drive>_<frame>_<side>.png``):
    input, predicted depth, the sparse truth's points and the relative error at them, stacked, with the
    Abs Rel (Garg crop, 80 m); ``name`` as ``<date>/<drive> <frame> <l|r>``. Returns ``(picture, Abs Rel)`` each."""
    import cv2

    from semidepth.evaluation.inference import load_inference_model
    from semidepth.evaluation.protocol import EvalSettings

    if not frames:
        raise ValueError("heldout_pictures: expected at least one frame, got none")
    net = load_inference_model(model, height, width)
    settings = EvalSettings(max_depth=MAX_DEPTH_M)
    kernel = np.ones((POINT_SIZE, POINT_SIZE), np.uint8)
    out = []
    for name, image, truth_path in frames:
        rgb, truth, pred, valid, top, abs_rel = _heldout_frame(net, image, truth_path, settings)
        rel = np.where(valid, np.abs(pred - truth) / np.maximum(truth, 1e-6), -1.0).astype(np.float32)
        shown = cv2.dilate(valid.astype(np.uint8), kernel) > 0
        points = f"truth: annotated points (1/m; grey: none), {int(valid.sum()):,} points"
        error = f"|pred - truth| / truth at the points (0-{ERROR_MAX:g}), Abs Rel {abs_rel:.3f}"
        panels = [
            _label(rgb, f"{name}: input"),
            _label(_coloured(_inverse(pred), "magma", top, np.ones_like(valid)), "predicted depth (1/m)"),
            _label(_coloured(cv2.dilate(_inverse(truth).astype(np.float32), kernel), "magma", top, shown), points),
            _label(_coloured(cv2.dilate(rel, kernel), "inferno", ERROR_MAX, shown), error),
        ]
        path = out_dir / f"heldout_{name.replace('/', '_').replace(' ', '_')}.png"
        ok, png = cv2.imencode(".png", cv2.cvtColor(np.concatenate(panels), cv2.COLOR_RGB2BGR))
        if not ok:
            raise ValueError(f"{path}: the picture could not be encoded")
        write_bytes_atomic(path, png.tobytes())
        out.append((path, float(abs_rel)))
    return out


def baseline_line(network: float, baseline: float, truth: str) -> str:
    """One sentence: whether the network's Abs Rel beat the image-blind baseline's against ``truth``, and by how much."""
    if not (network > 0 and baseline > 0):
        raise ValueError(
            f"baseline_line: expected positive Abs Rel values, got network {network!r} and baseline {baseline!r}"
        )
    change = (baseline - network) / baseline
    if change > 0:
        return (
            f"Against {truth}, the network's Abs Rel {network:.3f} is {change:.0%} below the image-blind baseline's "
            f"{baseline:.3f}: it learned depth from the image beyond the scene's average layout."
        )
    return (
        f"Against {truth}, the network's Abs Rel {network:.3f} did **not** beat the image-blind baseline's {baseline:.3f} "
        f"({-change:.0%} above it): it has not learned more than the scene's average layout."
    )


def audit_table(reports: dict[str, Path]) -> str:
    """Markdown: the audit's Table-1 rows per drive, camera and motion compensation, then over all drives
    (metrics: mean over frames; fractions pooled), then the paper's row. ``reports``: drive -> ``report.json``."""
    if not reports:
        raise ValueError("audit_table: expected at least one audit report, got none")
    head = f"| drive | cam | deskew | frames | overlap | {' | '.join(METRIC_NAMES)} | artifacts |\n"
    head += "|---|---|---|---:|---:|" + "---:|" * len(METRIC_NAMES) + "---:|\n"

    def line(label: str, g: dict) -> str:
        cells = [f"{100 * g['overlap_fraction']:.2f}%" if g.get("overlap_fraction") is not None else "n/a"]
        cells += [f"{g[k]:.4f}" if g.get(k) is not None else "n/a" for k in METRIC_NAMES]
        cells.append(f"{100 * g['artifact_fraction']:.2f}%" if g.get("artifact_fraction") is not None else "")
        head = f"| {label} | {g.get('cam', '')} | {g.get('deskew', '')} | {g.get('frames', '')} | "
        return head + " | ".join(cells) + " |\n"

    rows, pooled = [], {}
    for name, path in reports.items():
        doc = json.loads(path.read_text())
        for g in doc["summary"]:
            rows.append(line(name, g))
            pooled.setdefault((g["cam"], str(g["deskew"])), []).append(g)
        paper = doc["paper_raw_lidar_row"]
    for (cam, deskew), groups in pooled.items() if len(reports) > 1 else ():
        frames = sum(g["frames"] for g in groups)
        points = sum(g["n_points"] for g in groups)
        overlap = sum(g["n_points"] * (g["overlap_fraction"] or 0) for g in groups)
        far = sum(g["n_points"] * (g["overlap_fraction"] or 0) * (g["artifact_fraction"] or 0) for g in groups)
        known = [k for k in METRIC_NAMES if all(g.get(k) is not None for g in groups)]
        mean = {k: sum(g[k] * g["frames"] for g in groups) / frames for k in known}
        fractions = {"overlap_fraction": overlap / points if points else None}
        fractions["artifact_fraction"] = far / overlap if overlap else None
        rows.append(line(f"all {len(reports)} drives", dict(cam=cam, deskew=deskew, frames=frames) | mean | fractions))
    rows.append(line("paper (Eigen, raw LiDAR)", {**paper, "artifact_fraction": None}))
    return head + "".join(rows)


def learning_curves(
    metrics: Path,
    out: Path,
    final: float | None = None,
    baseline: float | None = None,
    final_label: str = "evaluation vs dense truth",
    baseline_label: str = "image-blind baseline",
) -> Path:
    """PNG ``out``: a run's training loss per step and held-out Abs Rel per validation (``metrics.jsonl``),
    the final evaluation's Abs Rel as a point and a baseline's as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semidepth.train.loop import read_metrics

    records = read_metrics(metrics)
    train, val = (
        np.array([(r["step"], r[key]) for r in records if r.get(key) is not None], dtype=float).reshape(-1, 2)
        for key in ("total", "val_abs_rel")
    )
    if not len(train):
        raise ValueError(f"{metrics}: no training step recorded")
    fig, (ax_loss, ax_val) = plt.subplots(1, 2, figsize=(12, 3.6))
    ax_loss.plot(train[:, 0], train[:, 1], lw=0.6, alpha=0.45, label="per step")
    k = max(1, len(train) // 20)
    smooth = np.convolve(train[:, 1], np.ones(k) / k, mode="valid")
    ax_loss.plot(train[k - 1 :, 0], smooth, lw=1.8, label=f"mean of {k} steps")
    ax_loss.set(xlabel="step", ylabel="total loss", title="training loss", yscale="log")
    ax_loss.legend(fontsize=8)
    if len(val):
        ax_val.plot(val[:, 0], val[:, 1], "o-", label="validation during training (held-out annotated maps)")
    if final is not None:
        ax_val.plot([train[-1, 0]], [final], "s", ms=8, label=f"{final_label}: {final:.3f}")
    if baseline is not None:
        ax_val.axhline(baseline, ls="--", c="0.4", lw=1, label=f"{baseline_label} {baseline:.3g}")
    ax_val.set(xlabel="step", ylabel="Abs Rel", title="held-out Abs Rel")
    ax_val.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def training_section(
    config: dict, train_name: str, train_frames: int, test_name: str, test_frames: int, metrics: Path
) -> str:
    """What a run trained, from its config and ``metrics.jsonl``."""
    from semidepth.losses.recipes import INGREDIENTS
    from semidepth.train.loop import read_metrics

    records = read_metrics(metrics)
    steps = [r for r in records if "total" in r]
    val = [r for r in records if "val_seconds" in r]
    train_s, val_s = sum(r["seconds"] for r in steps), sum(r["val_seconds"] for r in val)
    milestones = ", ".join(f"{m:.0%}" for m in config["lr_milestones"])
    ingredients = ", ".join(f"{k} `{config[k]}`" for k in INGREDIENTS)
    lr_term = "" if config["use_lr"] else ", no left-right term"
    return (
        "synth -> project -> audit-occlusions -> cache (audited targets: the projected maps minus the audit's 'farther' "
        "pixels) -> train (scoring the held-out drive as it goes) -> evaluate.\n\n"
        f"- Data: synthetic drive {train_name} ({train_frames} frames; training: the frames with annotated maps) and "
        f"{test_name} ({test_frames} frames, held out: validation and evaluation only).\n"
        f"- Network: {config['encoder']} encoder at {config['height']}x{config['width']}, batch {config['batch_size']}, "
        f"{len(steps)} steps, seed {config['seed']}, mode `{config['mode']}`{lr_term}.\n"
        f"- Recipe `{config['recipe']}`: {ingredients}.\n"
        f"- Adam {tuple(config['betas'])}, learning rate {config['lr']:g}, x{config['lr_gamma']:g} at {milestones} of the steps.\n"
        f"- Time: training {train_s:.0f} s ({train_s / max(len(steps), 1):.2f} s/step), validation {val_s:.1f} s "
        f"({len(val)} times). A CPU demo: the figures show learning on a small world, not the paper's accuracy."
    )


VALIDATION = ("val_abs_rel", "val_rmse", "val_a1")


def validation_table(metrics: Path) -> str:
    """Markdown table of the validation lines of a ``metrics.jsonl``: step, Abs Rel, RMSE, delta1."""
    from semidepth.train.loop import read_metrics

    rows = [r for r in read_metrics(metrics) if "val_abs_rel" in r]
    if not rows:
        return "(no validation during training)"

    head = "| step | held-out Abs Rel | RMSE (m) | delta1 |\n|---:|---:|---:|---:|\n"
    cells = [[r["step"], *("n/a" if r.get(k) is None else f"{r[k]:.4f}" for k in VALIDATION)] for r in rows]
    return head + "".join("| " + " | ".join(map(str, c)) + " |\n" for c in cells)
