"""``semidepth evaluate``: a network, or another method's predictions, on the protocol of choice.
Every option is declared once (:mod:`kitbase.options`): on :class:`Options` or the classes of :data:`OPTION_CLASSES`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from kitbase.metrics import DEFAULT_METRIC_SET, METRIC_SETS, metric_set
from kitbase.options import given, option
from semidepth.commands import add_in_order
from semidepth.evaluation.files import PREDICTION_KINDS
from semidepth.evaluation.frames import FRAMES_GROUP, Roots
from semidepth.evaluation.protocol import (
    MONODEPTH2_STEREO_FACTOR,
    PROTOCOL_GROUP,
    PROTOCOL_GROUP_HELP,
    SCALINGS,
    SELECTION_PROTOCOL,
    TRUTH_GROUP,
    Choices,
)
from semidepth.evaluation.report import Running

SCALING_HINT = (
    "say how they are scaled: --scaling median (monocular methods), --scaling fixed --scale-factor {factor:g} "
    "(monodepth2's stereo models), or --scaling none (metric depths)"
)
WHAT_GROUP = "what is scored (one of)"
_what = partial(option, group=WHAT_GROUP)  # an option listed under WHAT_GROUP
_frames_option = partial(option, group=FRAMES_GROUP)


@dataclass(frozen=True)
class Options:
    """The command's own options: what is scored, which frames, how scaled, what is written."""

    checkpoint: Path | None = _what(
        None,
        help="a model file (RUN_DIR/depth_net.pt) or a training checkpoint "
        "(RUN_DIR/checkpoint.pt); both run the network at its training size",
    )
    predictions: Path | None = _what(
        None,
        help="another method's (N, H, W) predictions, one per line of --split (or one map for all)",
        metavar="FILE.npy",
    )
    predictions_split: Path | None = _what(
        None,
        help="the split file whose lines --predictions follows, when not --split's: each image scored takes the "
        "row of the line naming it (monodepth2's --eval_eigen_to_benchmark: predictions for splits/eigen's "
        "697 lines, --split splits/eigen_benchmark's 652)",
        metavar="FILE",
    )
    prediction_kind: str = _what(
        "disparity",
        help="disparity (monodepth2's --ext_disp_to_eval: depth = 1 / value) or depth in metres (default disparity)",
        choices=PREDICTION_KINDS,
    )
    scaling: str | None = _what(
        None,
        help="per-image median scaling (monocular methods), a fixed factor, affine-inverse (per image, the "
        "least-squares scale and shift of inverse depth over the scored pixels: relative models such as "
        "MiDaS and Depth Anything's; an aligned inverse depth below 1 / max depth, or not positive, becomes "
        "1 / max depth, and the JSON counts the non-positive ones), or none; default none for --checkpoint "
        "(metric), required with --predictions",
        choices=SCALINGS,
    )
    scale_factor: float | None = _what(
        None, help=f"with --scaling fixed (default {MONODEPTH2_STEREO_FACTOR:g}, monodepth2's stereo factor)"
    )
    split: Path | None = _frames_option(None, help="split file (monodepth2 or SemiDepth 4-column format)")
    cache: Path | None = _frames_option(None, help="test cache (kittiprep cache); roots from its provenance")
    selection: Path | None = _frames_option(
        None,
        help="KITTI's depth_selection/val_selection_cropped (image/, groundtruth_depth/, ...; its frames are the KB "
        f"window): scored on --protocol {SELECTION_PROTOCOL} unless told (the protocol choices given one by one start "
        "from its); a --predictions file holds one row per groundtruth_depth file, its frames in file-name order",
        metavar="DIR",
    )
    strict: bool = _frames_option(
        False,
        help="any image not scored (a split line naming a missing frame or truth) is an error; by default it is "
        "skipped, counted on the first line and in the JSON, and listed at the end",
        switch=True,
    )
    metrics: str = option(
        DEFAULT_METRIC_SET,
        help="the metric set shown and written: "
        + "; ".join(f"{n}: {m.whose} ({', '.join(m.keys())})" for n, m in METRIC_SETS.items())
        + f" (default {DEFAULT_METRIC_SET})",
        choices=tuple(METRIC_SETS),
    )
    gt_depths: Path | None = option(
        None,
        help="monodepth2's exported truth (export_gt_depth.py, or semidepth export-gt): one map per line of "
        "--split, in its order; monodepth2's own need the --protocol it was exported for (refused without: its "
        "contents do not say), semidepth export-gt's files say it",
        group=TRUTH_GROUP,
        metavar="FILE.npz",
    )
    save_predictions: Path | None = option(
        None,
        help="with --checkpoint: write the (N, h, w) inverse depths (1/m) at the network's size, in the order scored",
        metavar="FILE.npy",
    )
    out: Path | None = option(None, help="write metrics JSON here")
    verify: bool = option(False, help="with --cache: check every sample against its build-time checksum", switch=True)

    def __post_init__(self) -> None:
        if (self.checkpoint is None) == (self.predictions is None):
            raise ValueError("give --checkpoint (a network) or --predictions (another method's .npy), one of them")
        if sum(v is not None for v in (self.split, self.cache, self.selection)) != 1:
            raise ValueError(
                "give --split (with --raw, and --annotated for the annotated maps), --cache or --selection: one of them"
            )
        if self.verify and self.cache is None:
            raise ValueError("--verify checks a --cache's samples; give --cache")
        if self.predictions_split is not None and (self.predictions is None or self.split is None):
            raise ValueError(
                "--predictions-split names the lines a --predictions "
                "file follows; give it with --predictions and --split"
            )

    @property
    def per_line(self) -> bool:
        return self.predictions is not None or self.gt_depths is not None

    @property
    def source(self) -> Path:
        return self.split or self.cache or self.selection


# The option classes of the command, in the order their flags are listed.
OPTION_CLASSES = (Choices, Options, Roots, Running)


@dataclass(frozen=True)
class Given:
    """What the command line gave, read into the option classes."""

    options: Options
    choices: Choices
    roots: Roots
    running: Running

    @classmethod
    def read(cls, args: argparse.Namespace) -> Given:
        return cls(*(kind(**given(args, kind)) for kind in (Options, Choices, Roots, Running)))


def _protocol(g: Given):
    """The truth and the pixels scored: ``--protocol``, or the choices one by one."""
    from kitbase.protocol import WINDOW_CROP_FRACTIONS
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.files import check_gt_lines, file_protocol, read_gt_record
    from semidepth.evaluation.protocol import PROTOCOLS, choose

    o, choices = g.options, g.choices
    exported_for, protocol = None, choices.protocol
    if o.gt_depths is not None:
        if o.split is None:
            raise ValueError("--gt-depths holds one map per line of a split file; give that file as --split")
        record = read_gt_record(o.gt_depths)
        if record is not None:
            check_gt_lines(record, o.gt_depths, read_split(o.split))
        elif protocol is None:
            raise ValueError(
                f"{o.gt_depths}: a monodepth2 gt_depths file does not say whose truth it holds (semidepth's and "
                f"eigen's differ on the same pixels): give --protocol ({', '.join(PROTOCOLS)})"
            )
        exported_for = file_protocol(record, protocol, o.gt_depths)
    pixels_given = {k: v for k, v in choices.given().items() if k not in ("kind", "lidar_depth", "lidar_pixels")}
    if o.selection is not None and protocol is None and not pixels_given:
        protocol = SELECTION_PROTOCOL  # the selection's frames are the KB window: the server's pixels
    # With --selection, the choices given one by one start from its protocol's pixels.
    start = SELECTION_PROTOCOL if o.selection is not None else None
    truth, settings = choose(protocol, gt_file=o.gt_depths, exported_for=exported_for, start=start, **choices.given())
    if o.selection is not None and settings.crop not in ("none", *WINDOW_CROP_FRACTIONS):
        raise ValueError(
            f"{o.selection}: its frames are already cut to the KB window, and the {settings.crop} crop's fractions "
            f"are of the full frame: score it with --crop none (--protocol {SELECTION_PROTOCOL}, "
            "the default here) or garg_window (the Garg fractions of the window)"
        )
    return truth, settings


def _scaling(o: Options):
    from semidepth.evaluation.protocol import Scaling

    if o.scaling is None:
        if o.predictions is not None:
            raise ValueError(f"--predictions: {SCALING_HINT.format(factor=MONODEPTH2_STEREO_FACTOR)}")
        if o.scale_factor is not None:
            raise ValueError("--scale-factor goes with --scaling fixed")
        return Scaling()
    if o.scaling == "fixed":
        return Scaling("fixed", o.scale_factor if o.scale_factor is not None else MONODEPTH2_STEREO_FACTOR)
    if o.scale_factor is not None:
        raise ValueError(f"--scale-factor goes with --scaling fixed, not {o.scaling}")
    return Scaling(o.scaling)


def evaluation(g: Given):
    """The :class:`~semidepth.evaluation.report.Evaluation` the command line asks for."""
    from semidepth.evaluation.report import Evaluation

    truth, pixels = _protocol(g)
    return Evaluation(truth, pixels, _scaling(g.options), metric_set(g.options.metrics), g.running)


def _frames(g: Given, gt):
    """The images to score, the ones skipped, and the line count a per-line file follows."""
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.frames import Frames, items_from_cache, items_from_selection, split_items

    o, roots = g.options, g.roots
    if o.selection is not None:
        if o.gt_depths is not None or g.choices.ground_truth not in (None, "annotated"):
            raise ValueError(
                "--selection holds its own truth (groundtruth_depth/): leave out --gt-depths and --ground-truth"
            )
        items, missing = items_from_selection(o.selection)
        return Frames(items, missing, len(items) + len(missing))  # a selection's rows: every groundtruth_depth file
    if o.cache is not None:
        if o.per_line:
            raise ValueError("--predictions and --gt-depths follow a split file's lines; give --split, not --cache")
        return Frames(*items_from_cache(o.cache, roots, gt, o.verify))
    # Another method's predictions need no image: only what the truth needs is read
    # (a gt_depths file alone, the annotated maps alone, or the raw scans).
    items = split_items(roots, o.split, gt, o.per_line, images=o.predictions is None)
    return Frames(*items, read_split(o.split).lines if o.per_line else None)


def run(args: argparse.Namespace) -> int:
    import sys

    from kittiprep.io.splits import read_split
    from semidepth.evaluation.files import PredictionFile
    from semidepth.evaluation.report import write_report
    from semidepth.evaluation.run import evaluate_checkpoint, evaluate_prediction_file

    g = Given.read(args)
    o = g.options
    scoring = evaluation(g)
    if o.predictions is not None and (g.running.post_process or o.save_predictions):
        raise ValueError("--post-process and --save-predictions run a network; they do not go with --predictions")
    frames = _frames(g, scoring.truth)
    total = len(frames.items) + len(frames.missing)

    def refuse(missing: dict[str, str]) -> None:  # --strict: any image not scored, before --save-predictions
        if o.strict and missing:
            name, reason = next(iter(missing.items()))
            raise ValueError(
                f"{o.source}: {len(missing)} of its {total} images are not scored (the first: {name}, {reason}); "
                "--strict refuses any skip"
            )

    refuse(frames.missing)
    if o.predictions is not None:
        predicted = read_split(o.predictions_split) if o.predictions_split is not None else None
        report = evaluate_prediction_file(PredictionFile(o.predictions, o.prediction_kind, predicted), frames, scoring)
    else:
        report = evaluate_checkpoint(
            o.checkpoint, frames, scoring, save_predictions=o.save_predictions, before_writing=refuse
        )
    refuse(report.missing)
    if o.out:
        write_report(report, o.out)
    print("\n".join((report.counts_line(), report.protocol_line(), scoring.metrics.line(), report.table())))
    if report.scale_line() is not None:
        print(report.scale_line())
    warning = report.kind_warning()
    if warning is not None:
        print(warning, file=sys.stderr)
    if g.running.post_process:
        print(
            "predictions post-processed (Monodepth's flip blend); the "
            "paper's Table 1 and its released test code score the image alone"
        )
    print(report.worst_table())
    for line in report.missing_lines():
        print(line)
    if o.save_predictions:
        print(f"predictions (inverse depth, 1/m, at the network's size, in the order scored): {o.save_predictions}")
    if o.out:
        print(f"metrics JSON: {o.out}")
    return 0


# Where each option field's flag is listed in --help (the order it has always had): every field
# of the option classes once.
HELP_ORDER = (
    (Options, ("checkpoint", "predictions", "predictions_split", "prediction_kind", "scaling", "scale_factor")),
    (Options, ("split", "cache", "selection", "strict")),
    (Roots, ("raw", "image_ext")),
    (Choices, ("protocol", "crop", "min_depth", "max_depth", "truth_range", "kb_crop")),
    (Options, ("metrics",)),
    (Choices, ("ground_truth", "lidar_depth", "lidar_pixels")),
    (Roots, ("annotated",)),
    (Options, ("gt_depths",)),
    (Roots, ("dense",)),
    (Running, ("height", "width", "device", "post_process")),
    (Options, ("save_predictions", "out")),
    (Running, ("progress",)),
    (Options, ("verify",)),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="score a trained network (or another method's predictions) on the Eigen split or a cache"
    )
    titles = (WHAT_GROUP, FRAMES_GROUP, PROTOCOL_GROUP, TRUTH_GROUP)
    groups = {t: p.add_argument_group(t, PROTOCOL_GROUP_HELP if t == PROTOCOL_GROUP else None) for t in titles}
    add_in_order(p, HELP_ORDER, groups)
    p.set_defaults(func=run)
