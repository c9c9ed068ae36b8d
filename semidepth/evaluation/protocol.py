"""The field's evaluation protocols on KITTI, their one home (:data:`PROTOCOLS`, described in
``semidepth/evaluation/README.md``), and :func:`score`, the one scoring function.

A protocol is a ground truth (:class:`TruthSpec`) and the pixels scored on it
(:class:`EvalSettings`); its crop fractions, depth range and KB window are
:mod:`kitbase.protocol`'s. Predictions are clamped to the depth range under every protocol;
how a method's output becomes metres is :class:`Scaling`, no part of a protocol.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from kitbase.errors import check_choice
from kitbase.metrics import DepthMetrics, depth_metrics
from kitbase.options import flag_name, option
from kitbase.protocol import (
    CROPS,
    DEFAULT_CROP,
    DEFAULT_TRUTH_RANGE,
    KB_HEIGHT,
    KB_WIDTH,
    MAX_DEPTH_M,
    MIN_DEPTH_M,
    TRUTH_RANGES,
    WINDOW_CROP_FRACTIONS,
    check_depth_range,
    crop_mask,
    kb_mask,
)
from kittiprep.geometry.lidar_truth import LIDAR_DEPTHS, LIDAR_PIXELS

# The SemiDepth paper's Table 1 (semi-supervised) on the 652 Eigen test frames with an annotated map.
PAPER_IMAGES = 652
PAPER_TABLE1 = {
    "abs_rel": 0.078,
    "sq_rel": 0.417,
    "rmse": 3.464,
    "rmse_log": 0.126,
    "a1": 0.923,
    "a2": 0.984,
    "a3": 0.995,
}


GROUND_TRUTHS = ("annotated", "lidar")
FROM_FILE = "gt_depths"
_WORDS = {  # a LiDAR truth's choices in words: for the metrics JSON, for the printed line
    "velodyne_x": ("Velodyne forward distance (monodepth2's)", "Velodyne x"),
    "camera_z": ("camera z, as kittiprep project writes", "camera z"),
    "centres": ("nearest pixel centre, nearest point per pixel", "pixel centres"),
    "monodepth2": ("monodepth2's export_gt_depth.py pixels (one up-left) and merge", "monodepth2 export pixels"),
}


@dataclass(frozen=True)
class TruthSpec:
    """The ground truth: ``annotated``, ``lidar`` (``lidar_depth`` ``velodyne_x``, monodepth2's, or
    ``camera_z``; ``lidar_pixels`` ``centres`` or ``monodepth2``, its export's rule) or
    ``gt_depths`` (a monodepth2 ``file``, holding the truth of protocol ``exported_for`` as the
    file records it or its user says; None: not said)."""

    kind: str = "annotated"
    lidar_depth: str = "velodyne_x"
    lidar_pixels: str = "centres"
    file: Path | None = None
    exported_for: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in (*GROUND_TRUTHS, FROM_FILE):
            raise ValueError(f"ground truth: expected one of {GROUND_TRUTHS} or a gt_depths file, got {self.kind!r}")
        check_choice("lidar depth", self.lidar_depth, LIDAR_DEPTHS)
        check_choice("lidar pixels", self.lidar_pixels, LIDAR_PIXELS)
        if (self.kind == FROM_FILE) != (self.file is not None):
            raise ValueError("ground truth: a gt_depths file goes with kind 'gt_depths', and only with it")
        if self.exported_for is not None and self.kind != FROM_FILE:
            raise ValueError("ground truth: the protocol a file was exported for goes with a gt_depths file only")

    def describe(self) -> dict:
        """What the metrics JSON records of the truth."""
        if self.kind == "annotated":
            return {"ground_truth": "annotated", "what": "KITTI's annotated depth maps (Uhrig et al. 2017)"}
        if self.kind == "lidar":
            what = f"raw scan, no motion compensation, {_WORDS[self.lidar_depth][0]}, {_WORDS[self.lidar_pixels][0]}"
            return {"ground_truth": "lidar", "depth": self.lidar_depth, "pixels": self.lidar_pixels, "what": what}
        what = "monodepth2's exported maps, one per split line"
        return {"ground_truth": "gt_depths", "file": str(self.file), "exported_for": self.exported_for, "what": what}

    def record(self) -> str:
        """The truth's choices as an exported file records them (JSON)."""
        return json.dumps({k: getattr(self, k) for k in _TRUTH_KEYS}, sort_keys=True)

    def line(self) -> str:
        """For the printed protocol line."""
        if self.kind == "annotated":
            return "annotated maps"
        if self.kind == "lidar":
            return f"raw LiDAR ({_WORDS[self.lidar_depth][1]}, {_WORDS[self.lidar_pixels][1]})"
        return f"monodepth2 gt_depths ({self.file})"


@dataclass(frozen=True)
class EvalSettings:
    """The pixels scored: crop, depth range (predictions are always clamped to it), which truth
    counts (``positive``: every pixel with truth; ``depth_range``: inside the range) and
    ``kb_crop`` (the input cut to the KB window before inference, only its pixels scored)."""

    crop: str = DEFAULT_CROP
    min_depth: float = MIN_DEPTH_M
    max_depth: float = MAX_DEPTH_M
    truth_range: str = DEFAULT_TRUTH_RANGE
    kb_crop: bool = False

    def __post_init__(self) -> None:
        check_choice("crop", self.crop, CROPS)
        check_choice("truth range", self.truth_range, TRUTH_RANGES)
        check_depth_range(self.min_depth, self.max_depth)
        if self.crop in WINDOW_CROP_FRACTIONS and not self.kb_crop:
            raise ValueError(f"crop {self.crop!r} is of the KB window: it goes with the KB crop")

    def truth_words(self) -> str:
        """Which truth is scored, in a few words."""
        if self.truth_range == "positive":
            return "every pixel with truth"
        return f"truth within {self.min_depth:g}-{self.max_depth:g} m"


def scored_pixels(
    pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) clamped prediction and (N,) truth over :func:`scored_mask`'s pixels, row-major, of
    (H, W) ``pred`` (m) and ``gt`` (0: none)."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = scored_mask(gt, settings, region)
    return np.clip(pred[mask], settings.min_depth, settings.max_depth), gt[mask]


def scored_mask(gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: the pixels whose truth counts, within the crop (and the KB window, ``region``)."""
    lo, hi = settings.min_depth, settings.max_depth
    valid = gt > 0 if settings.truth_range == "positive" else (gt > lo) & (gt < hi)
    mask = valid & crop_mask(*gt.shape, settings.crop)
    if settings.kb_crop:
        mask &= kb_mask(*gt.shape)
    return mask & region if region is not None else mask


@dataclass(frozen=True)
class Scaling:
    """How a prediction is scaled before the clamp: ``none`` (metric, this project's networks);
    ``median``: per image, times median(truth) / median(prediction) over the scored pixels
    (monodepth2's default); ``fixed``: times ``factor`` (its ``--eval_stereo``: 5.4);
    ``affine-inverse``: per image, the least-squares s, t of the inverse depths x, depth =
    1 / max(s x + t, 1 / max depth) (MiDaS's relative models and disparity cap)."""

    kind: str = "none"
    factor: float = 1.0

    def __post_init__(self) -> None:
        check_choice("scaling", self.kind, SCALINGS)
        if not (np.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"scale factor: expected a positive number, got {self.factor!r}")
        if self.kind != "fixed" and self.factor != 1.0:
            raise ValueError(f"scale factor {self.factor} given with scaling {self.kind!r}: it applies to 'fixed' only")

    @property
    def needs_truth(self) -> bool:
        """Whether each image's scale is taken from its truth."""
        return self.kind in ("median", AFFINE_INVERSE)

    def describe(self) -> dict:
        return {"scaling": self.kind, "scale_factor": self.factor}

    def words(self) -> str:
        """For the printed protocol line."""
        return {
            "none": "no scaling",
            "median": "per-image median scaling",
            "fixed": f"scaled by {self.factor:g}",
            AFFINE_INVERSE: "per-image least-squares scale and shift of inverse depth",
        }[self.kind]


AFFINE_INVERSE = "affine-inverse"
SCALINGS = ("none", "median", "fixed", AFFINE_INVERSE)
# monodepth2's STEREO_SCALE_FACTOR: its stereo models' disparities to metres.
MONODEPTH2_STEREO_FACTOR = 5.4


@dataclass(frozen=True)
class Fit:
    """One image's scaling: ``scale``, ``shift`` (t, 1/m, affine only) and, affine, the scored
    pixels whose aligned inverse depth was not positive (``nonpositive``: set to the cap)."""

    kind: str
    scale: float
    shift: float = 0.0
    nonpositive: int = 0

    @property
    def degenerate(self) -> bool:
        """Whether no finite scale (and shift) was fitted: the image cannot be scored."""
        return not (np.isfinite(self.scale) and np.isfinite(self.shift))

    def depth(self, pred: np.ndarray, max_depth: float) -> np.ndarray:
        """``pred`` (m) under this fit, not clamped (but for the affine fit's cap at ``max_depth``)."""
        if self.kind != AFFINE_INVERSE:
            return pred * self.scale
        with np.errstate(divide="ignore"):
            aligned = self.scale / pred + self.shift
        return 1.0 / np.maximum(aligned, 1.0 / max_depth)


def fit_scaling(pred: np.ndarray, gt: np.ndarray, scaling: Scaling, max_depth: float) -> Fit:
    """The :class:`Fit` of one image's (N,) unclamped prediction and truth (m) at its scored
    pixels. NaN (:attr:`Fit.degenerate`) for a truth-taken scale without pixels, or an affine fit
    with fewer than two finite positive inverse depths (the only ones it uses), or all equal."""
    if scaling.kind in ("fixed", "none"):
        return Fit(scaling.kind, scaling.factor)  # factor 1 without scaling
    if scaling.kind == "median":
        return Fit("median", float(np.median(gt) / np.median(pred)) if pred.size else float("nan"))
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = 1.0 / pred.astype(np.float64), 1.0 / gt.astype(np.float64)
    usable = np.isfinite(x) & (x > 0)
    x, y = x[usable], y[usable]
    if x.size < 2 or np.ptp(x) == 0:
        return Fit(AFFINE_INVERSE, float("nan"), float("nan"))
    design = np.stack([x, np.ones_like(x)], axis=1)
    (s, t), *_ = np.linalg.lstsq(design, y, rcond=None)
    return Fit(AFFINE_INVERSE, float(s), float(t), int(np.count_nonzero(s * x + t <= 0)))


def score(
    pred: np.ndarray,
    gt: np.ndarray,
    settings: EvalSettings,
    scaling: Scaling = Scaling(),
    region: np.ndarray | None = None,
) -> tuple[DepthMetrics | None, Fit]:
    """The one scoring function: ``(metrics, fit)`` of an (H, W) unclamped prediction (m) scaled
    by ``scaling`` then clamped, against ``gt`` (0: none) over :func:`scored_mask`'s pixels;
    metrics None when the fit is degenerate. ValueError for two shapes."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = scored_mask(gt, settings, region)
    p, g = pred[mask].astype(np.float64), gt[mask]
    fit = fit_scaling(p, g, scaling, settings.max_depth)
    if fit.degenerate:
        return None, fit
    return depth_metrics(np.clip(fit.depth(p, settings.max_depth), settings.min_depth, settings.max_depth), g), fit


def evaluate_image(
    pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None
) -> DepthMetrics:
    """:func:`score` of a metric prediction (no scaling): its metrics alone."""
    return score(pred, gt, settings, region=region)[0]


def beyond_lidar_region(sparse: np.ndarray, halfwidth: int = 10) -> np.ndarray:
    """(H, W) bool: the pixels above the highest LiDAR target of the columns within ``halfwidth``
    (the paper's Figure 1 argument)."""
    height, width = sparse.shape
    rows = np.where(sparse > 0, np.arange(height)[:, None], height)
    top = rows.min(axis=0)
    pad = np.pad(top, halfwidth, mode="edge")
    top = np.min(np.lib.stride_tricks.sliding_window_view(pad, 2 * halfwidth + 1), axis=1)
    return np.arange(height)[:, None] < top[None, :]


@dataclass(frozen=True)
class Protocol:
    """A named protocol: its truth, its pixels, and one line saying whose it is."""

    name: str
    truth: TruthSpec
    settings: EvalSettings
    whose: str


_WHOSE = {
    "semidepth": "the SemiDepth paper's Table 1 (Monodepth's --garg_crop on the annotated maps)",
    "eigen_benchmark": "monodepth2's eigen_benchmark",
    "eigen": "monodepth2's eigen",
    "garg_kb": "BTS's offline eval: eigen_test_files_with_gt, --garg_crop --do_kb_crop, "
    "the Garg crop of the full frame",
    "garg_kb_window": "AdaBins' evaluate.py, BTS-derived online evals: --garg_crop --do_kb_crop, "
    "the window's Garg fractions",
    "kitti_benchmark": "the KITTI depth-prediction server's pixels: every truth pixel in the KB window",
}
_ANNOTATED = TruthSpec("annotated")
PROTOCOLS = {
    name: Protocol(name, truth, settings, _WHOSE[name])
    for name, truth, settings in (
        ("semidepth", _ANNOTATED, EvalSettings()),
        ("eigen_benchmark", _ANNOTATED, EvalSettings(crop="none", truth_range="positive")),
        ("eigen", TruthSpec("lidar", "velodyne_x", "monodepth2"), EvalSettings()),
        ("garg_kb", _ANNOTATED, EvalSettings(kb_crop=True)),
        ("garg_kb_window", _ANNOTATED, EvalSettings(crop="garg_window", kb_crop=True)),
        ("kitti_benchmark", _ANNOTATED, EvalSettings(crop="none", truth_range="positive", kb_crop=True)),
    )
}
PROTOCOL_NAMES = tuple(PROTOCOLS)
DEFAULT_PROTOCOL = "semidepth"
SELECTION_PROTOCOL = "kitti_benchmark"  # a val_selection_cropped folder's (its frames are the KB window)
CUSTOM = "custom"

# The command line's names of the choices a protocol fixes.
PROTOCOL_GROUP = "protocol"
PROTOCOL_GROUP_HELP = (
    "a named protocol fixes the truth and the pixels scored; without one, each choice below defaults to "
    f"{DEFAULT_PROTOCOL}'s. A choice that contradicts the protocol named is refused"
)
TRUTH_GROUP = "ground truth"
_pixels_option = partial(option, group=PROTOCOL_GROUP)  # an option listed under PROTOCOL_GROUP
_truth_option = partial(option, group=TRUTH_GROUP)


@dataclass(frozen=True)
class Choices:
    """The command line's protocol by name, or its choices one by one (None: not given)."""

    protocol: str | None = _pixels_option(
        None,
        help="; ".join(f"{name}: {p.whose}" for name, p in PROTOCOLS.items())
        + f" (default: the choices given, else {DEFAULT_PROTOCOL})",
        choices=PROTOCOL_NAMES,
    )
    crop: str | None = _pixels_option(
        None,
        help=f"(default {DEFAULT_CROP}); garg_window: the Garg fractions of the KB window's shape "
        "(AdaBins' evaluate.py), with --kb-crop",
        choices=CROPS,
    )
    min_depth: float | None = _pixels_option(
        None, help=f"depth range, metres: predictions are clamped to it (default {MIN_DEPTH_M:g})"
    )
    max_depth: float | None = _pixels_option(None, help=f"(default {MAX_DEPTH_M:g})")
    truth_range: str | None = _pixels_option(
        None,
        help="depth_range: truth within the depth range is scored (default); positive: every pixel with truth",
        choices=TRUTH_RANGES,
    )
    kb_crop: bool | None = _pixels_option(
        None,
        help=f"cut every input to {KB_WIDTH} x {KB_HEIGHT} from the bottom, centred (BTS's do_kb_crop), before "
        "inference; only that window is scored (--protocol garg_kb: with the Garg crop of the full frame, as BTS's "
        "offline eval; AdaBins' evaluate.py takes the Garg fractions of the window's shape, other pixels)",
        switch=True,
    )
    ground_truth: str | None = _truth_option(
        None,
        help="annotated maps (default) or raw LiDAR (the scan in the image's camera, no motion compensation, "
        "nearest point)",
        choices=GROUND_TRUTHS,
    )
    lidar_depth: str | None = _truth_option(
        None,
        help="with --ground-truth lidar: the point's forward distance in the Velodyne frame (monodepth2's, "
        "default) or its camera z (what kittiprep project writes)",
        choices=LIDAR_DEPTHS,
    )
    lidar_pixels: str | None = _truth_option(
        None,
        help="with --ground-truth lidar: the nearest pixel centre (default) or monodepth2's export_gt_depth.py "
        "(one pixel up-left; --protocol eigen uses it)",
        choices=LIDAR_PIXELS,
    )

    def given(self) -> dict:
        """The choices given one by one, as :func:`choose` takes them."""
        out = {k: getattr(self, "ground_truth" if k == "kind" else k) for k in (*_TRUTH_KEYS, *_PIXEL_CHOICES)}
        return {k: v for k, v in out.items() if v is not None}


_TRUTH_KEYS = ("kind", "lidar_depth", "lidar_pixels")  # TruthSpec's choices (kind: Choices.ground_truth)
_PIXEL_CHOICES = ("crop", "min_depth", "max_depth", "truth_range", "kb_crop")  # EvalSettings'


def _flag(key: str) -> str:
    """The flag of one of :func:`choose`'s choices."""
    return flag_name(Choices, "ground_truth" if key == "kind" else key)


def protocol_name(truth: TruthSpec, settings: EvalSettings) -> str:
    """The protocol ``truth`` and ``settings`` make, or :data:`CUSTOM`. A ``gt_depths`` file holds
    its ``exported_for``'s truth (which ``eigen_benchmark`` shares with ``semidepth``); without
    one its numbers are no protocol's (``semidepth`` and ``eigen`` score the same pixels)."""
    if truth.kind == FROM_FILE:
        exported = PROTOCOLS.get(truth.exported_for)
        truth = exported.truth if exported is not None else None
    return next((p.name for p in PROTOCOLS.values() if p.truth == truth and p.settings == settings), CUSTOM)


def choose(
    protocol: str | None,
    *,
    gt_file: Path | None = None,
    exported_for: str | None = None,
    start: str | None = None,
    **given,
) -> tuple[TruthSpec, EvalSettings]:
    """The truth and pixels of protocol ``protocol``, or without one of the choices ``given``
    (:class:`TruthSpec`'s and :class:`EvalSettings`' fields; None: not given), each defaulting to
    ``exported_for``'s (the protocol ``gt_file`` records), else ``start``'s, else the default's.

    Raises:
        ValueError: an unknown name or choice, a choice that contradicts the protocol named (no
            number carries a protocol's name it does not follow), a LiDAR choice without it.
    """
    unknown = set(given) - set(_TRUTH_KEYS) - set(_PIXEL_CHOICES)
    if unknown:
        raise TypeError(f"choose: unknown choices {sorted(unknown)}")
    given = {k: v for k, v in given.items() if v is not None}
    truth_given = {k: v for k, v in given.items() if k in _TRUTH_KEYS}
    if gt_file is not None and truth_given:
        raise ValueError(f"--gt-depths is the ground truth; leave out {', '.join(map(_flag, truth_given))}")
    if protocol is None:
        lidar_only = sorted(_flag(k) for k in truth_given if k != "kind")
        if lidar_only and truth_given.get("kind", PROTOCOLS[DEFAULT_PROTOCOL].truth.kind) != "lidar":
            raise ValueError(f"{', '.join(lidar_only)} go with --ground-truth lidar")
        truth = TruthSpec(**truth_given)
        base = exported_for if gt_file is not None and exported_for in PROTOCOLS else start
        pixels = {k: v for k, v in given.items() if k in _PIXEL_CHOICES}
        settings = replace(PROTOCOLS[base].settings if base is not None else EvalSettings(), **pixels)
    else:
        check_choice("protocol", protocol, PROTOCOL_NAMES)
        p = PROTOCOLS[protocol]
        for key, value in given.items():
            fixed = getattr(p.truth if key in _TRUTH_KEYS else p.settings, key)
            if value != fixed:
                flag, head = _flag(key), f"--protocol {protocol} ({p.whose}) scores"
                if isinstance(fixed, bool):
                    raise ValueError(f"{head} {'with' if fixed else 'without'} {flag}: leave out one of them")
                shown = f"{fixed:g}" if isinstance(fixed, float) else fixed
                raise ValueError(
                    f"{head} with {flag} {shown}; {flag} {value} is another protocol: leave out one of them"
                )
        truth, settings = p.truth, p.settings
    if gt_file is not None:
        truth = TruthSpec(FROM_FILE, file=gt_file, exported_for=exported_for if exported_for is not None else protocol)
    return truth, settings


def whose(name: str) -> str:
    """Whose protocol ``name`` (:func:`protocol_name`'s answer) is."""
    return PROTOCOLS[name].whose if name in PROTOCOLS else "choices of one's own, no published protocol"
