"""``semidepth evaluate``: a network, or another method's predictions, on the protocol of choice."""

from __future__ import annotations

import argparse
from pathlib import Path

SCALING_HINT = (
    "say how they are scaled: --scaling median (monocular methods), --scaling fixed --scale-factor {factor:g} "
    "(monodepth2's stereo models), or --scaling none (metric depths)"
)


def _path(value: str | None) -> Path | None:
    return Path(value) if value else None


def _protocol(args: argparse.Namespace):
    """The truth and the pixels scored: ``--protocol``, or the choices one by one."""
    from kitbase.protocol import WINDOW_CROP_FRACTIONS
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.files import check_gt_lines, file_protocol, read_gt_record
    from semidepth.evaluation.protocol import PROTOCOLS, SELECTION_PROTOCOL, choose

    exported_for, protocol = None, args.protocol
    if args.gt_depths is not None:
        if args.split is None:
            raise ValueError("--gt-depths holds one map per line of a split file; give that file as --split")
        record = read_gt_record(args.gt_depths)
        if record is not None:
            check_gt_lines(record, args.gt_depths, read_split(args.split))
        elif protocol is None:
            raise ValueError(
                f"{args.gt_depths}: a monodepth2 gt_depths file does not say whose truth it holds (semidepth's and "
                f"eigen's differ on the same pixels): give --protocol ({', '.join(PROTOCOLS)})"
            )
        exported_for = file_protocol(record, protocol, Path(args.gt_depths))
    settings_given = {
        "crop": args.crop,
        "min_depth": args.min_depth,
        "max_depth": args.max_depth,
        "truth_range": args.truth_range,
        "kb_crop": args.kb_crop,
    }
    if args.selection is not None and protocol is None and all(v is None for v in settings_given.values()):
        protocol = SELECTION_PROTOCOL  # the selection's frames are the KB window: the server's pixels
    # With --selection, the choices given one by one start from its protocol's pixels.
    start = SELECTION_PROTOCOL if args.selection is not None else None
    truth, settings = choose(
        protocol,
        gt_file=_path(args.gt_depths),
        exported_for=exported_for,
        start=start,
        kind=args.ground_truth,
        lidar_depth=args.lidar_depth,
        lidar_pixels=args.lidar_pixels,
        **settings_given,
    )
    if args.selection is not None and settings.crop not in ("none", *WINDOW_CROP_FRACTIONS):
        raise ValueError(
            f"{args.selection}: its frames are already cut to the KB window, and the {settings.crop} crop's fractions "
            f"are of the full frame: score it with --crop none (--protocol {SELECTION_PROTOCOL}, "
            "the default here) or garg_window (the Garg fractions of the window)"
        )
    return truth, settings


def _scaling(args: argparse.Namespace):
    from semidepth.evaluation.protocol import MONODEPTH2_STEREO_FACTOR, Scaling

    if args.scaling is None:
        if args.predictions is not None:
            raise ValueError(f"--predictions: {SCALING_HINT.format(factor=MONODEPTH2_STEREO_FACTOR)}")
        if args.scale_factor is not None:
            raise ValueError("--scale-factor goes with --scaling fixed")
        return Scaling()
    if args.scaling == "fixed":
        return Scaling("fixed", args.scale_factor if args.scale_factor is not None else MONODEPTH2_STEREO_FACTOR)
    if args.scale_factor is not None:
        raise ValueError(f"--scale-factor goes with --scaling fixed, not {args.scaling}")
    return Scaling(args.scaling)


def _refuse_skips(missing: dict[str, str], source: str, total: int) -> None:
    """--strict: any image not scored is an error naming the first."""
    if missing:
        name, reason = next(iter(missing.items()))
        raise ValueError(
            f"{source}: {len(missing)} of its {total} images are not scored (the first: {name}, {reason}); "
            "--strict refuses any skip"
        )


def _items(args: argparse.Namespace, gt, per_line: bool):
    """The images to score, the ones skipped, and the split's line count (per-line files)."""
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.run import items_from_cache, items_from_selection, items_from_split

    sources = [
        name
        for name, value in (("--split", args.split), ("--cache", args.cache), ("--selection", args.selection))
        if value
    ]
    if len(sources) != 1:
        raise ValueError(
            "give --split (with --raw, and --annotated for the annotated maps), --cache or --selection: one of them"
        )
    if args.selection is not None:
        if args.gt_depths is not None or args.ground_truth not in (None, "annotated"):
            raise ValueError(
                "--selection holds its own truth (groundtruth_depth/): leave out --gt-depths and --ground-truth"
            )
        items, missing = items_from_selection(Path(args.selection))
        return items, missing, len(items) + len(missing)
    if args.cache is not None:
        if per_line:
            raise ValueError("--predictions and --gt-depths follow a split file's lines; give --split, not --cache")
        items, missing = items_from_cache(
            Path(args.cache),
            _path(args.raw),
            _path(args.annotated),
            _path(args.truth),
            args.image_ext,
            verify=args.verify,
            gt=gt,
        )
        return items, missing, None
    lines = read_split(args.split).lines if per_line else None
    # Another method's predictions need no image: only what the truth needs is read
    # (a gt_depths file alone, the annotated maps alone, or the raw scans).
    items, missing = items_from_split(
        _path(args.raw),
        _path(args.annotated),
        Path(args.split),
        _path(args.truth),
        args.image_ext,
        gt=gt,
        per_line=per_line,
        images=args.predictions is None,
    )
    return items, missing, lines


def run(args: argparse.Namespace) -> int:
    import sys

    from kitbase.metrics import metric_set
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.run import evaluate_checkpoint, evaluate_prediction_file, write_report

    (gt, settings), scaling, metrics = _protocol(args), _scaling(args), metric_set(args.metrics)
    if (args.checkpoint is None) == (args.predictions is None):
        raise ValueError("give --checkpoint (a network) or --predictions (another method's .npy), one of them")
    if args.verify and args.cache is None:
        raise ValueError("--verify checks a --cache's samples; give --cache")
    if args.predictions_split is not None and (args.predictions is None or args.split is None):
        raise ValueError(
            "--predictions-split names the lines a --predictions file follows; give it with --predictions and --split"
        )
    if args.predictions is not None and (args.post_process or args.save_predictions):
        raise ValueError("--post-process and --save-predictions run a network; they do not go with --predictions")
    per_line = args.predictions is not None or args.gt_depths is not None
    items, missing, lines = _items(args, gt, per_line)
    source = args.split or args.cache or args.selection
    total = len(items) + len(missing)
    if args.strict:
        _refuse_skips(missing, source, total)

    def refuse(not_scored: dict[str, str]) -> None:  # --strict: before --save-predictions is written
        if args.strict:
            _refuse_skips(not_scored, source, total)

    if args.predictions is not None:
        predicted = read_split(args.predictions_split) if args.predictions_split is not None else None
        rows = (
            lines if args.selection is None else len(items) + len(missing)
        )  # a selection's: every groundtruth_depth file
        report = evaluate_prediction_file(
            Path(args.predictions),
            args.prediction_kind,
            items,
            missing,
            settings,
            gt,
            scaling,
            rows,
            progress=not args.quiet,
            predicted=predicted,
        )
    else:
        report = evaluate_checkpoint(
            Path(args.checkpoint),
            items,
            missing,
            settings,
            args.height,
            args.width,
            progress=not args.quiet,
            device=args.device,
            post_process=args.post_process,
            gt=gt,
            lines=lines,
            save_predictions=_path(args.save_predictions),
            scaling=scaling,
            before_writing=refuse,
        )
    refuse(report.missing)
    report.metrics = metrics
    if args.out:
        write_report(report, Path(args.out))
    print(report.counts_line())
    print(report.protocol_line())
    print(metrics.line())
    print(report.table())
    if report.scale_line() is not None:
        print(report.scale_line())
    warning = report.kind_warning()
    if warning is not None:
        print(warning, file=sys.stderr)
    if args.post_process:
        print(
            "predictions post-processed (Monodepth's flip blend); the paper's Table 1 and its released test code score the image alone"
        )
    print(report.worst_table())
    for line in report.missing_lines():
        print(line)
    if args.save_predictions:
        print(f"predictions (inverse depth, 1/m, at the network's size, in the order scored): {args.save_predictions}")
    if args.out:
        print(f"metrics JSON: {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kitbase.metrics import DEFAULT_METRIC_SET, METRIC_SETS
    from kitbase.protocol import CROPS, DEFAULT_CROP, KB_HEIGHT, KB_WIDTH, MAX_DEPTH_M, MIN_DEPTH_M, TRUTH_RANGES
    from kittiprep.commands.common import add_image_ext_option
    from kittiprep.geometry.lidar_truth import LIDAR_DEPTHS, LIDAR_PIXELS
    from semidepth.commands.predict import add_model_options, add_post_process_option
    from semidepth.evaluation.files import PREDICTION_KINDS
    from semidepth.evaluation.protocol import (
        DEFAULT_PROTOCOL,
        GROUND_TRUTHS,
        MONODEPTH2_STEREO_FACTOR,
        PROTOCOLS,
        SCALINGS,
        SELECTION_PROTOCOL,
    )

    p = sub.add_parser(
        "evaluate", help="score a trained network (or another method's predictions) on the Eigen split or a cache"
    )
    what = p.add_argument_group("what is scored (one of)")
    what.add_argument(
        "--checkpoint",
        default=None,
        help="a model file (RUN_DIR/depth_net.pt) or a training checkpoint "
        "(RUN_DIR/checkpoint.pt); both run the network at its training size",
    )
    what.add_argument(
        "--predictions",
        default=None,
        metavar="FILE.npy",
        help="another method's (N, H, W) predictions, one per line of --split (or one map for all)",
    )
    what.add_argument(
        "--predictions-split",
        default=None,
        metavar="FILE",
        help="the split file whose lines --predictions follows, when not --split's: each image scored takes the "
        "row of the line naming it (monodepth2's --eval_eigen_to_benchmark: predictions for splits/eigen's "
        "697 lines, --split splits/eigen_benchmark's 652)",
    )
    what.add_argument(
        "--prediction-kind",
        choices=PREDICTION_KINDS,
        default="disparity",
        help="disparity (monodepth2's --ext_disp_to_eval: depth = 1 / value) or depth in metres (default disparity)",
    )
    what.add_argument(
        "--scaling",
        choices=SCALINGS,
        default=None,
        help="per-image median scaling (monocular methods), a fixed factor, affine-inverse (per image, the "
        "least-squares scale and shift of inverse depth over the scored pixels: relative models such as "
        "MiDaS and Depth Anything's; an aligned inverse depth below 1 / max depth, or not positive, becomes "
        "1 / max depth, and the JSON counts the non-positive ones), or none; default none for --checkpoint "
        "(metric), required with --predictions",
    )
    what.add_argument(
        "--scale-factor",
        type=float,
        default=None,
        help=f"with --scaling fixed (default {MONODEPTH2_STEREO_FACTOR:g}, monodepth2's stereo factor)",
    )
    frames = p.add_argument_group("which frames")
    frames.add_argument("--split", default=None, help="split file (monodepth2 or SemiDepth 4-column format)")
    frames.add_argument("--cache", default=None, help="test cache (kittiprep cache); roots from its provenance")
    frames.add_argument(
        "--selection",
        default=None,
        metavar="DIR",
        help="KITTI's depth_selection/val_selection_cropped (image/, groundtruth_depth/, ...; its frames are the "
        f"KB window): scored on --protocol {SELECTION_PROTOCOL} unless told (the protocol choices given "
        f"one by one start from its); a --predictions file holds one row per groundtruth_depth file, "
        "its frames in file-name order",
    )
    frames.add_argument(
        "--strict",
        action="store_true",
        help="any image not scored (a split line naming a missing frame or truth) is an error; by default it is "
        "skipped, counted on the first line and in the JSON, and listed at the end",
    )
    frames.add_argument("--raw", default=None, help="KITTI raw root")
    add_image_ext_option(frames)
    protocol = p.add_argument_group(
        "protocol",
        "a named protocol fixes the truth and the pixels scored; without one, each choice below defaults to "
        f"{DEFAULT_PROTOCOL}'s. A choice that contradicts the protocol named is refused",
    )
    protocol.add_argument(
        "--protocol",
        choices=tuple(PROTOCOLS),
        default=None,
        help="; ".join(f"{name}: {p.whose}" for name, p in PROTOCOLS.items())
        + f" (default: the choices given, else {DEFAULT_PROTOCOL})",
    )
    protocol.add_argument(
        "--crop",
        choices=CROPS,
        default=None,
        help=f"(default {DEFAULT_CROP}); garg_window: the Garg fractions of the KB window's shape "
        "(AdaBins' evaluate.py), with --kb-crop",
    )
    protocol.add_argument(
        "--min-depth",
        type=float,
        default=None,
        help=f"depth range, metres: predictions are clamped to it (default {MIN_DEPTH_M:g})",
    )
    protocol.add_argument("--max-depth", type=float, default=None, help=f"(default {MAX_DEPTH_M:g})")
    protocol.add_argument(
        "--truth-range",
        choices=TRUTH_RANGES,
        default=None,
        help="depth_range: truth within the depth range is scored (default); positive: every pixel with truth",
    )
    protocol.add_argument(
        "--kb-crop",
        action="store_true",
        default=None,
        help=f"cut every input to {KB_WIDTH} x {KB_HEIGHT} from the bottom, centred (BTS's do_kb_crop), before "
        "inference; only that window is scored (--protocol garg_kb: with the Garg crop of the "
        "full frame, as BTS's offline eval; AdaBins' evaluate.py takes the Garg "
        "fractions of the window's shape, other pixels)",
    )
    p.add_argument(
        "--metrics",
        choices=tuple(METRIC_SETS),
        default=DEFAULT_METRIC_SET,
        help="the metric set shown and written: "
        + "; ".join(f"{n}: {m.whose} ({', '.join(m.keys())})" for n, m in METRIC_SETS.items())
        + f" (default {DEFAULT_METRIC_SET})",
    )
    truth = p.add_argument_group("ground truth")
    truth.add_argument(
        "--ground-truth",
        choices=GROUND_TRUTHS,
        default=None,
        help="annotated maps (default) or raw LiDAR (the scan in the image's camera, no motion compensation, "
        "nearest point)",
    )
    truth.add_argument(
        "--lidar-depth",
        choices=LIDAR_DEPTHS,
        default=None,
        help="with --ground-truth lidar: the point's forward distance in the Velodyne frame (monodepth2's, "
        "default) or its camera z (what kittiprep project writes)",
    )
    truth.add_argument(
        "--lidar-pixels",
        choices=LIDAR_PIXELS,
        default=None,
        help="with --ground-truth lidar: the nearest pixel centre (default) or monodepth2's export_gt_depth.py "
        "(one pixel up-left; --protocol eigen uses it)",
    )
    truth.add_argument(
        "--annotated", default=None, help="annotated depth root ({train,val}/<drive>/proj_depth/groundtruth)"
    )
    truth.add_argument(
        "--gt-depths",
        default=None,
        metavar="FILE.npz",
        help="monodepth2's exported truth (export_gt_depth.py, or semidepth export-gt): one map per line of "
        "--split, in its order; monodepth2's own need the --protocol it was exported for (refused without: its "
        "contents do not say), semidepth export-gt's files say it",
    )
    truth.add_argument(
        "--truth", default=None, help="synthetic world only: truth root with <drive>/depth/image_02 (dense truth)"
    )
    add_model_options(p)
    add_post_process_option(p)
    p.add_argument(
        "--save-predictions",
        default=None,
        metavar="FILE.npy",
        help="with --checkpoint: write the (N, h, w) inverse depths (1/m) at the network's size, in the order scored",
    )
    p.add_argument("--out", default=None, help="write metrics JSON here")
    p.add_argument("--quiet", action="store_true")
    p.add_argument(
        "--verify", action="store_true", help="with --cache: check every sample against its build-time checksum"
    )
    p.set_defaults(func=run)
