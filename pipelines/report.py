"""``report.md`` of a pipeline run: the audit summary, the evaluation table, pictures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kittiprep.metrics import METRIC_NAMES


def metrics_table(rows: dict[str, dict], paper: dict | None = None) -> str:
    """Markdown table in the paper's column order."""
    head = "| | " + " | ".join(METRIC_NAMES) + " |\n|---|" + "---|" * len(METRIC_NAMES) + "\n"
    body = "".join(f"| {label} | " + " | ".join(f"{m[k]:.4f}" if m.get(k) is not None else "n/a" for k in METRIC_NAMES) + " |\n"
                   for label, m in rows.items())
    if paper:
        body += "| paper | " + " | ".join(f"{paper[k]:.3f}" for k in METRIC_NAMES) + " |\n"
    return head + body


def prediction_pictures(model: Path, image: Path, out_dir: Path, height: int, width: int) -> tuple[Path, Path]:
    """Copy of the input and its predicted depth picture (colour-mapped inverse depth)."""
    from kittiprep.io.images import read_rgb, write_rgb
    from semidepth.evaluation.inference import load_inference_model, predict_inverse_depth
    from semidepth.evaluation.predict import colorize_inverse_depth

    net = load_inference_model(model, height, width)
    rgb = read_rgb(image)
    rho = predict_inverse_depth(net.model, rgb, net.height, net.width)
    inp, pred = out_dir / "input.png", out_dir / "predicted_depth.png"
    write_rgb(inp, rgb)
    write_rgb(pred, colorize_inverse_depth(rho))
    return inp, pred


def write_report(path: Path, title: str, sections: list[tuple[str, str]]) -> None:
    """Write ``report.md``: a title and (heading, markdown) sections."""
    text = f"# {title}\n\n" + "".join(f"## {h}\n\n{body.rstrip()}\n\n" for h, body in sections)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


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
