"""``semidepth predict``: depth maps of images, or a KITTI submission; every option declared once
(:mod:`kitbase.options`) on :class:`Options` or :class:`~semidepth.evaluation.report.Running`."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from kitbase.options import given, option
from kitbase.protocol import KB_HEIGHT, KB_WIDTH
from semidepth.commands import add_in_order
from semidepth.evaluation.pictures import NEAREST_SHOWN_M
from semidepth.evaluation.report import Running


def run(args: argparse.Namespace) -> int:
    import sys

    from semidepth.evaluation.files import check_submission_inputs, submission_warnings
    from semidepth.evaluation.predict import check_colour_image, output_paths, predict_images, write_submission

    o, running = Options(**given(args, Options)), Running(**given(args, Running))
    images = [Path(p) for p in args.images]
    out = o.out or o.kitti_submission
    if o.out is not None:
        output_paths(images, out)  # refuses colliding names before the network loads
    if out.exists() and not out.is_dir():
        flag = "--out" if o.out is not None else "--kitti-submission"
        raise NotADirectoryError(f"{flag} {out}: is a file; expected a folder for the depth maps")
    missing = [str(p) for p in images if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"{missing[0]}: no such image" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
        )
    if o.kitti_submission is not None:
        check_submission_inputs(images, out, o.kb_crop)  # every input's suffix and size, before the network loads
    for image in images:
        check_colour_image(image, o.kb_crop)
    net = running.load(o.checkpoint)
    if o.kitti_submission is not None:
        zipped = write_submission(net, images, out, o.kb_crop)
        print(
            f"{out}: {len(images)} depth maps (uint16, depth x 256, named and sized as the images); {zipped}: the "
            "same, at the zip's root, for the benchmark's server"
        )
        for line in submission_warnings(images):
            print(line, file=sys.stderr)
        return 0
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise NotADirectoryError(
            f"--out {out}: a part of the path is a file; expected a folder for the depth maps"
        ) from None
    for depth, color in predict_images(net, images, out, o.max_depth, o.kb_crop, o.colormap):
        print(f"{depth}  {color}")
    return 0


@dataclass(frozen=True)
class Options:
    """The command's own options (the images are its positional arguments; how the network runs
    is :class:`~semidepth.evaluation.report.Running`)."""

    checkpoint: Path = option(
        help="a model file (RUN_DIR/depth_net.pt) or a training checkpoint (RUN_DIR/checkpoint.pt)"
    )
    out: Path | None = option(
        None, help="folder for <stem>_depth.png and <stem>_color.png (two inputs with one stem are refused)"
    )
    kitti_submission: Path | None = option(
        None,
        help="instead of --out: the KITTI depth-prediction server's folder, one uint16 PNG (depth x 256) per image, "
        "named and sized as the image, and DIR.zip holding them at its root (checked against the devkit's rules)",
        metavar="DIR",
    )
    kb_crop: bool = option(
        False,
        help=f"the network sees each image's bottom-centred {KB_WIDTH} x {KB_HEIGHT} window "
        "(BTS's do_kb_crop); 0 (no estimate) outside",
        switch=True,
    )
    colormap: bool = option(
        False,
        help=f"with --out: also <stem>_colormap.png, the depth on one fixed scale "
        f"({NEAREST_SHOWN_M:g} m to the depth cap) with a colour bar",
        switch=True,
    )
    max_depth: float | None = option(None, help="depth cap in metres (default: the model file's depth range)")

    def __post_init__(self) -> None:
        if (self.out is None) == (self.kitti_submission is None):
            raise ValueError(
                "give --out (a folder of <stem>_depth.png) or --kitti-submission (the benchmark's folder), one of them"
            )
        if self.kitti_submission is not None and (self.colormap or self.max_depth is not None):
            raise ValueError(
                "--colormap and --max-depth go with --out; a submission "
                "holds the maps alone, at the model's depth range"
            )


# Where each option field's flag is listed in --help: every field of the option classes once.
HELP_ORDER = (
    (Options, ("checkpoint", "out", "kitti_submission", "kb_crop", "colormap")),
    (Running, ("height", "width", "device")),
    (Options, ("max_depth",)),
    (Running, ("post_process",)),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="depth for images of any size (KITTI uint16 PNG + a colour picture)")
    p.add_argument("images", nargs="+")
    add_in_order(p, HELP_ORDER)
    p.set_defaults(func=run)
