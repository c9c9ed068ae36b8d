"""What an evaluation is and what it reports: :class:`Evaluation` (what is scored, how the
network runs: built once by the command), the per-image rows and their means
(:class:`EvalReport`), the printed table and the metrics JSON."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kitbase.atomic import write_text_atomic
from kitbase.metrics import DEFAULT_METRIC_SET, DepthMetrics, MetricSet, metric_set
from kitbase.options import option
from kittiprep.io.frame_selection import ANNOTATED_MISSING
from semidepth.device import DEVICES
from semidepth.evaluation.files import PREDICTION_KINDS
from semidepth.evaluation.protocol import (
    PAPER_IMAGES,
    PAPER_TABLE1,
    EvalSettings,
    Scaling,
    TruthSpec,
    protocol_name,
    whose,
)

METRIC_GROUPS = ("sparse", "dense", "beyond_lidar")  # a row's metrics: the truth, the dense truth, beyond the LiDAR
KIND_FACTOR = 10.0  # a prediction this many times off the truth is of the wrong kind (kind_warning)


@dataclass
class EvalReport:
    """Per-image rows (every metric, natural units) and means of :data:`METRIC_GROUPS`, how the
    predictions were made (``inference``), and ``metrics``: the set shown and written."""

    settings: EvalSettings
    inference: dict = field(default_factory=dict)
    per_image: list[dict] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    means: dict[str, DepthMetrics] = field(default_factory=dict)
    truth: TruthSpec = TruthSpec()
    scaling: Scaling = Scaling()
    metrics: MetricSet = field(default_factory=lambda: metric_set(DEFAULT_METRIC_SET))

    def protocol_name(self) -> str:
        """The named protocol the numbers follow, or ``custom``."""
        return protocol_name(self.truth, self.settings)

    def protocol(self) -> dict:
        """Which protocol the numbers follow, for the JSON."""
        name = self.protocol_name()
        return {
            "name": name,
            "whose": whose(name),
            **self.truth.describe(),
            "crop": self.settings.crop,
            "kb_crop": self.settings.kb_crop,
            "truth_range": self.settings.truth_range,
            "depth_range_m": [self.settings.min_depth, self.settings.max_depth],
            "resolution": "each image's own (full) size",
            **self.scaling.describe(),
        }

    def protocol_line(self) -> str:
        """The protocol in one printed line, so that no one compares these numbers with others'."""
        s, name = self.settings, self.protocol_name()
        kb = ", KB crop (352 x 1216 window)" if s.kb_crop else ""
        network = "height" in self.inference  # not another method's file
        training = " (training's validation scores at the training size: not comparable)" if network else ""
        return (
            f"protocol: {name} ({whose(name)}): {self.truth.line()}, {s.crop} crop{kb}, {s.truth_words()}, predictions "
            f"clamped to {s.min_depth:g}-{s.max_depth:g} m, full resolution, {self.scaling.words()}{training}"
        )

    def counts_line(self) -> str:
        """How many images were scored and skipped: the first printed line."""
        skipped = len(self.missing)
        return f"scored {self.count('sparse')} images, skipped {skipped}" + (
            " (listed at the end; --strict refuses any skip)" if skipped else ""
        )

    def paper_comparable(self) -> bool:
        """Whether the paper's Table 1 row stands beside these numbers (the one rule): its protocol,
        no scaling, its metric set, and its :data:`PAPER_IMAGES` images, every other line skipped
        only for having no annotated map (the Eigen split's 697 less 45)."""
        return (
            self.protocol_name() == "semidepth"
            and self.scaling.kind == "none"
            and self.metrics.name == DEFAULT_METRIC_SET
            and self.count("sparse") == PAPER_IMAGES
            and all(reason == ANNOTATED_MISSING for reason in self.missing.values())
        )

    def table(self) -> str:
        """The means in the metric set's columns, and the paper's row where :meth:`paper_comparable`."""
        keys = self.metrics.keys()
        width = max(10, *(len(k) + 2 for k in keys))
        lines = [f"{'':<24}" + "".join(f"{k:>{width}}" for k in keys)]
        for k, m in self.means.items():
            values = "".join(f"{v:>{width}.4f}" for v in self.metrics.values(m).values())
            lines.append(f"{f'{k} ({self.count(k)})':<24}{values}")
        if self.paper_comparable():
            lines.append(f"{'paper (Table 1, semi)':<24}" + "".join(f"{PAPER_TABLE1[k]:>{width}.3f}" for k in keys))
        return "\n".join(lines)

    def worst_table(self, rows: int = 20) -> str:
        """At most ``rows`` scored images, worst Abs Rel first."""
        scored = sorted((r for r in self.per_image if "sparse" in r), key=lambda r: -r["sparse"]["abs_rel"])
        lines = [
            f"per image, worst Abs Rel first ({min(rows, len(scored))} of {len(scored)}; all in the JSON):",
            f"  {'frame':<48}{'pixels':>9}{'abs_rel':>10}{'rmse':>10}{'a1':>8}",
        ]
        for r in scored[:rows]:
            m = r["sparse"]
            lines.append(f"  {r['name']:<48}{r['pixels']:>9,}{m['abs_rel']:>10.4f}{m['rmse']:>10.3f}{m['a1']:>8.3f}")
        return "\n".join(lines)

    def kind_warning(self, factor: float = KIND_FACTOR) -> str | None:
        """A warning line when another method's predictions, as scaled, sit more than ``factor``
        times off the truth (median of the images' medians), as depths read as disparities do,
        or the reverse; None otherwise, and with a scale taken from the truth (it hides the kind)."""
        rows = [r["median_depth_m"] for r in self.per_image if "median_depth_m" in r]
        if "kind" not in self.inference or self.scaling.needs_truth or not rows:
            return None
        pred, truth = (float(np.median([r[k] for r in rows])) for k in ("predicted", "truth"))
        off = max(pred / truth, truth / pred)
        if off <= factor:
            return None
        kind = self.inference["kind"]
        other = next(k for k in PREDICTION_KINDS if k != kind)
        return (
            f"warning: the median predicted depth, {pred:.3g} m, is {off:.0f}x {'below' if pred < truth else 'above'} "
            f"the truth's, {truth:.3g} m: are these {other} values? they were read with --prediction-kind {kind}"
        )

    def count(self, key: str) -> int:
        return sum(1 for r in self.per_image if key in r)

    def scale_ratios(self) -> dict | None:
        """With a scale taken from the truth, the images' median scale and spread over it
        (monodepth2's "Scaling ratios | med | std"), and affine the shifts' median and standard
        deviation (1/m) and the pixels not positive when aligned; None otherwise."""
        rows = [r for r in self.per_image if "scale" in r and np.isfinite(r["scale"])]
        if not self.scaling.needs_truth or not rows:
            return None
        ratios = np.array([r["scale"] for r in rows], dtype=np.float64)
        med = float(np.median(ratios))
        out = {"median": med, "std_over_median": float(np.std(ratios / med)), "images": int(ratios.size)}
        if "shift" in rows[0]:
            shifts = np.array([r["shift"] for r in rows], dtype=np.float64)
            out.update(
                shift_median=float(np.median(shifts)),
                shift_std=float(np.std(shifts)),
                nonpositive_pixels=int(sum(r["nonpositive"] for r in rows)),
            )
        return out

    def scale_line(self) -> str | None:
        """:meth:`scale_ratios` in one printed line, or None."""
        r = self.scale_ratios()
        if r is None:
            return None
        line = f"scaling ratios ({r['images']} images): median {r['median']:.3f}, "
        line += f"std / median {r['std_over_median']:.3f}"
        if "shift_median" in r:
            line += (
                f"; shifts (1/m): median {r['shift_median']:.4g}, std {r['shift_std']:.4g}; {r['nonpositive_pixels']} "
                "pixels with an aligned inverse depth not positive, set to 1 / max depth"
            )
        return line

    def to_json(self) -> dict:
        def shown(row: dict) -> dict:
            return {k: self.metrics.values(DepthMetrics(**v)) if k in METRIC_GROUPS else v for k, v in row.items()}

        return {
            "protocol": self.protocol(),
            "metric_set": self.metrics.describe(),
            "settings": vars(self.settings),
            "inference": self.inference,
            "images": len(self.per_image),
            "counts": {"scored": self.count("sparse"), "skipped": len(self.missing)},
            "missing": self.missing,
            "missing_ground_truth": [k for k, v in self.missing.items() if v == ANNOTATED_MISSING],
            "mean": {k: self.metrics.values(v) for k, v in self.means.items()},
            "scale_ratios": self.scale_ratios(),
            "per_image": [shown(r) for r in self.per_image],
        }

    def missing_lines(self) -> list[str]:
        """The images not scored: a count per reason, and a few names."""
        by_reason = {reason: [n for n, r in self.missing.items() if r == reason] for reason in self.missing.values()}
        return [
            f"{len(names)} images not scored, {reason}: " + ", ".join(names[:3]) + (" ..." if len(names) > 3 else "")
            for reason, names in by_reason.items()
        ]


@dataclass(frozen=True)
class Running:
    """How the network runs: input size (None: the model file's), device, post-processing, progress bar."""

    height: int | None = option(
        None, help="network input height (default: the size the model file says it was trained at)"
    )
    width: int | None = option(None, help="network input width (default: the model file's)")
    device: str = option("auto", help="where the network runs (default auto: CUDA when present)", choices=DEVICES)
    post_process: bool = option(
        False,
        help="Monodepth's post-processing: also predict the mirrored image and blend (mirrored prediction at the "
        "left border, plain at the right, their mean between; twice the inference time)",
        switch=True,
    )
    progress: bool = option(True, help=None, name="--quiet", switch=False)

    def __post_init__(self) -> None:
        for side, value in (("height", self.height), ("width", self.width)):
            if value is not None and value < 1:
                raise ValueError(f"network input {side}: expected a positive number of pixels, got {value}")

    def load(self, checkpoint: Path):
        """The network of ``checkpoint`` run so."""
        from semidepth.evaluation.inference import load_inference_model

        return load_inference_model(checkpoint, self.height, self.width, self.device, self.post_process)


@dataclass(frozen=True)
class Evaluation:
    """What is scored and how the network runs; the command builds it once from its options."""

    truth: TruthSpec = TruthSpec()
    pixels: EvalSettings = EvalSettings()
    scaling: Scaling = Scaling()
    metrics: MetricSet = metric_set(DEFAULT_METRIC_SET)
    running: Running = Running()

    def report(self, made: dict) -> EvalReport:
        """An empty report; ``made``: how the predictions were made."""
        return EvalReport(self.pixels, made, truth=self.truth, scaling=self.scaling, metrics=self.metrics)


def write_report(report: EvalReport, path: Path) -> None:
    def clean(obj):  # NaN: null
        if isinstance(obj, dict):
            return {k: clean(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [clean(v) for v in obj]
        return None if isinstance(obj, float) and obj != obj else obj

    write_text_atomic(path, json.dumps(clean(report.to_json()), indent=1) + "\n")
