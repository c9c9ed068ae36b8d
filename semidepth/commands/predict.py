"""``semidepth predict``."""

from __future__ import annotations

import argparse
from pathlib import Path

from semidepth.device import DEVICES


def run(args: argparse.Namespace) -> int:
    import sys

    from semidepth.evaluation.files import check_submission_inputs, submission_warnings
    from semidepth.evaluation.inference import load_inference_model
    from semidepth.evaluation.predict import check_colour_image, output_paths, predict_images, write_submission

    if (args.out is None) == (args.kitti_submission is None):
        raise ValueError(
            "give --out (a folder of <stem>_depth.png) or --kitti-submission (the benchmark's folder), one of them"
        )
    if args.kitti_submission is not None and (args.colormap or args.max_depth is not None):
        raise ValueError(
            "--colormap and --max-depth go with --out; a submission holds the maps alone, at the model's depth range"
        )
    images = [Path(p) for p in args.images]
    out = Path(args.out or args.kitti_submission)
    if args.out is not None:
        output_paths(images, out)  # refuses colliding names before the network loads
    if out.exists() and not out.is_dir():
        flag = "--out" if args.out is not None else "--kitti-submission"
        raise NotADirectoryError(f"{flag} {out}: is a file; expected a folder for the depth maps")
    missing = [str(p) for p in images if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"{missing[0]}: no such image" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
        )
    if args.kitti_submission is not None:
        check_submission_inputs(images, out, args.kb_crop)  # every input's suffix and size, before the network loads
    for image in images:
        check_colour_image(image, args.kb_crop)
    net = load_inference_model(args.checkpoint, args.height, args.width, args.device, args.post_process)
    if args.kitti_submission is not None:
        zipped = write_submission(net, images, out, args.kb_crop)
        print(
            f"{out}: {len(images)} depth maps (uint16, depth x 256, named and sized as the images); {zipped}: the same, "
            "at the zip's root, for the benchmark's server"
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
    for depth, color in predict_images(net, images, out, args.max_depth, args.kb_crop, args.colormap):
        print(f"{depth}  {color}")
    return 0


def add_model_options(p: argparse.ArgumentParser) -> None:
    """``--height``, ``--width`` and ``--device``, shared by ``predict`` and ``evaluate``."""
    p.add_argument(
        "--height",
        type=int,
        default=None,
        help="network input height (default: the size the model file says it was trained at)",
    )
    p.add_argument("--width", type=int, default=None, help="network input width (default: the model file's)")
    p.add_argument(
        "--device", choices=DEVICES, default="auto", help="where the network runs (default auto: CUDA when present)"
    )


def add_post_process_option(p: argparse.ArgumentParser) -> None:
    """``--post-process``, shared by ``predict`` and ``evaluate``."""
    p.add_argument(
        "--post-process",
        action="store_true",
        help="Monodepth's post-processing: also predict the mirrored image and blend (mirrored prediction at the "
        "left border, plain at the right, their mean between; twice the inference time)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    from kitbase.protocol import KB_HEIGHT, KB_WIDTH
    from semidepth.evaluation.pictures import NEAREST_SHOWN_M

    p = sub.add_parser("predict", help="depth for images of any size (KITTI uint16 PNG + a colour picture)")
    p.add_argument("images", nargs="+")
    p.add_argument(
        "--checkpoint",
        required=True,
        help="a model file (RUN_DIR/depth_net.pt) or a training checkpoint (RUN_DIR/checkpoint.pt)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="folder for <stem>_depth.png and <stem>_color.png (two inputs with one stem are refused)",
    )
    p.add_argument(
        "--kitti-submission",
        default=None,
        metavar="DIR",
        help="instead of --out: the KITTI depth-prediction server's folder, one uint16 PNG (depth x 256) per image, "
        "named and sized as the image, and DIR.zip holding them at its root (checked against the devkit's rules)",
    )
    p.add_argument(
        "--kb-crop",
        action="store_true",
        help=f"the network sees each image's bottom-centred {KB_WIDTH} x {KB_HEIGHT} window "
        "(BTS's do_kb_crop); 0 (no estimate) outside",
    )
    p.add_argument(
        "--colormap",
        action="store_true",
        help=f"with --out: also <stem>_colormap.png, the depth on one fixed scale "
        f"({NEAREST_SHOWN_M:g} m to the depth cap) with a colour bar",
    )
    add_model_options(p)
    p.add_argument(
        "--max-depth", type=float, default=None, help="depth cap in metres (default: the model file's depth range)"
    )
    add_post_process_option(p)
    p.set_defaults(func=run)
