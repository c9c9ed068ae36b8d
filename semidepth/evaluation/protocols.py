"""The field's named evaluation protocols on KITTI's Eigen test split, and choosing one.

A protocol is a ground truth (:class:`TruthSpec`) and the pixels scored on it
(:class:`EvalSettings`: crop, depth range, which truth counts). The three in use:

- ``semidepth`` (the default): the SemiDepth paper's Table 1 and Monodepth's
  ``--garg_crop`` evaluation: KITTI's annotated maps, truth within 1e-3..80 m, Garg crop.
- ``eigen_benchmark``: monodepth2's ``--eval_split eigen_benchmark``: the same annotated
  maps, but every pixel with truth (no crop, truth past 80 m kept); only the prediction is
  clamped to 1e-3..80 m.
- ``eigen``: monodepth2's ``--eval_split eigen``, the protocol of most published Eigen
  tables: the raw scan as its ``export_gt_depth.py`` makes it (Velodyne x, its pixels and
  merge, :func:`kittiprep.geometry.lidar_truth.lidar_truth_map`), truth within 1e-3..80 m,
  Garg crop (monodepth2 calls it the Eigen crop, with Garg's fractions).

- ``garg_kb``: BTS's offline eval (``bts_eval.py``, ``eval_with_pngs.py`` on
  ``eigen_test_files_with_gt.txt``, the 652 annotated frames, ``--garg_crop --do_kb_crop``):
  ``semidepth``'s truth and pixels, the input cut to the KB window before inference, its
  prediction pasted back into the full frame and the Garg crop applied there. AdaBins'
  ``evaluate.py`` and BTS-derived dataloaders' online eval (NeWCRFs and others) differ: they
  cut the truth to the window and apply the Garg fractions to the window's shape (for
  375 x 1242: rows 166-372, columns 56-1185 of the frame instead of 153-371, 44-1197), another
  pixel set: ``garg_kb_window`` (crop ``garg_window``, :data:`kitbase.protocol.WINDOW_CROP_FRACTIONS`).
- ``kitti_benchmark``: the KITTI depth-prediction server's pixels: every pixel with truth in
  the KB window (its ``val_selection_cropped`` frames are that window); predictions clamped
  to 1e-3..80 m as under every named protocol here (the server clamps nothing: a network's
  depth within that range scores the same). The server fills a prediction's missing (0)
  pixels by interpolation (the devkit's ``interpolateBackground``) before scoring; a full
  prediction, as ``semidepth predict`` writes, has none, and is scored here as there.

Median scaling and the stereo factor are not part of a protocol here: they say how a
method's output becomes metres (:class:`~semidepth.evaluation.evaluate.Scaling`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from kitbase.errors import KittiFormatError
from semidepth.evaluation.evaluate import EvalSettings
from semidepth.evaluation.field_files import GtRecord, truth_record
from semidepth.evaluation.truth import FROM_FILE, TruthSpec


@dataclass(frozen=True)
class Protocol:
    """A named protocol: its truth, its pixels, and one line saying whose it is."""

    name: str
    truth: TruthSpec
    settings: EvalSettings
    whose: str


PROTOCOLS = {
    p.name: p
    for p in (
        Protocol(
            "semidepth",
            TruthSpec("annotated"),
            EvalSettings(),
            "the SemiDepth paper's Table 1 (Monodepth's --garg_crop on the annotated maps)",
        ),
        Protocol(
            "eigen_benchmark",
            TruthSpec("annotated"),
            EvalSettings(crop="none", truth_range="positive"),
            "monodepth2's eigen_benchmark",
        ),
        Protocol("eigen", TruthSpec("lidar", "velodyne_x", "monodepth2"), EvalSettings(), "monodepth2's eigen"),
        Protocol(
            "garg_kb",
            TruthSpec("annotated"),
            EvalSettings(kb_crop=True),
            "BTS's offline eval: eigen_test_files_with_gt, --garg_crop --do_kb_crop, the Garg crop of the full frame",
        ),
        Protocol(
            "garg_kb_window",
            TruthSpec("annotated"),
            EvalSettings(crop="garg_window", kb_crop=True),
            "AdaBins' evaluate.py, BTS-derived online evals: --garg_crop --do_kb_crop, the window's Garg fractions",
        ),
        Protocol(
            "kitti_benchmark",
            TruthSpec("annotated"),
            EvalSettings(crop="none", truth_range="positive", kb_crop=True),
            "the KITTI depth-prediction server's pixels: every truth pixel in the KB window",
        ),
    )
}
PROTOCOL_NAMES = tuple(PROTOCOLS)
DEFAULT_PROTOCOL = "semidepth"
SELECTION_PROTOCOL = "kitti_benchmark"  # the default of a val_selection_cropped folder (its frames are the KB window)
CUSTOM = "custom"

# The command line's names of the choices a protocol fixes.
_TRUTH_FLAGS = {"kind": "--ground-truth", "lidar_depth": "--lidar-depth", "lidar_pixels": "--lidar-pixels"}
_SETTINGS_FLAGS = {
    "crop": "--crop",
    "min_depth": "--min-depth",
    "max_depth": "--max-depth",
    "truth_range": "--truth-range",
    "kb_crop": "--kb-crop",
}


def protocol_name(truth: TruthSpec, settings: EvalSettings) -> str:
    """The protocol ``truth`` and ``settings`` make, or :data:`CUSTOM`. A monodepth2 file
    (``gt_depths``) is the truth of the protocol it was exported for (``exported_for``, as
    :func:`choose` records it): the protocol of that truth whose pixels ``settings`` are
    (``semidepth`` and ``eigen_benchmark`` share the annotated maps). Without one, the file's
    numbers are no named protocol's (``semidepth`` and ``eigen`` score the same pixels of
    different truths)."""
    if truth.kind == FROM_FILE:
        exported = PROTOCOLS.get(truth.exported_for)
        same_truth = [p for p in PROTOCOLS.values() if exported is not None and p.truth == exported.truth]
        return next((p.name for p in same_truth if p.settings == settings), CUSTOM)
    for p in PROTOCOLS.values():
        if p.settings == settings and p.truth == truth:
            return p.name
    return CUSTOM


def choose(
    protocol: str | None,
    *,
    gt_file: Path | None = None,
    exported_for: str | None = None,
    start: str | None = None,
    **given,
) -> tuple[TruthSpec, EvalSettings]:
    """The truth and pixels of an evaluation, from a protocol's name and the choices given
    one by one (None: not given).

    Args:
        protocol: a name of :data:`PROTOCOLS`, or None: the choices given, each defaulting
            to :data:`DEFAULT_PROTOCOL`'s (with ``--ground-truth lidar``: pixel centres), or to
            ``exported_for``'s with a file that records it, or to ``start``'s.
        gt_file: a monodepth2 ``gt_depths.npz`` standing for the truth.
        exported_for: the protocol ``gt_file`` records it was exported for
            (:func:`file_protocol` checks ``protocol`` against it), or None: then the file is
            taken to hold ``protocol``'s truth, as its user says.
        start: with ``protocol`` None, the protocol whose pixels the choices given start from
            (a ``val_selection_cropped`` folder's: :data:`SELECTION_PROTOCOL`); None:
            :data:`DEFAULT_PROTOCOL`'s.
        given: ``kind``, ``lidar_depth``, ``lidar_pixels`` (:class:`TruthSpec`) and ``crop``,
            ``min_depth``, ``max_depth``, ``truth_range``, ``kb_crop`` (:class:`EvalSettings`).

    Raises:
        ValueError: an unknown name or choice, a choice that contradicts the protocol named
            (so that no number carries a protocol's name it does not follow), or a LiDAR
            choice without the LiDAR truth.
    """
    unknown = set(given) - set(_TRUTH_FLAGS) - set(_SETTINGS_FLAGS)
    if unknown:
        raise TypeError(f"choose: unknown choices {sorted(unknown)}")
    given = {k: v for k, v in given.items() if v is not None}
    if gt_file is not None:
        chosen = [_TRUTH_FLAGS[k] for k in given if k in _TRUTH_FLAGS]
        if chosen:
            raise ValueError(f"--gt-depths is the ground truth; leave out {', '.join(chosen)}")
    if protocol is None:
        truth_given = {k: v for k, v in given.items() if k in _TRUTH_FLAGS}
        lidar_only = sorted(_TRUTH_FLAGS[k] for k in truth_given if k != "kind")
        if lidar_only and truth_given.get("kind", PROTOCOLS[DEFAULT_PROTOCOL].truth.kind) != "lidar":
            raise ValueError(f"{', '.join(lidar_only)} go with --ground-truth lidar")
        truth = TruthSpec(**truth_given)
        if gt_file is not None and exported_for in PROTOCOLS:
            base = PROTOCOLS[exported_for].settings
        else:
            base = PROTOCOLS[start].settings if start is not None else EvalSettings()
        settings = replace(base, **{k: v for k, v in given.items() if k in _SETTINGS_FLAGS})
    else:
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol: expected one of {PROTOCOL_NAMES}, got {protocol!r}")
        p = PROTOCOLS[protocol]
        for key, value in given.items():
            fixed = getattr(p.truth if key in _TRUTH_FLAGS else p.settings, key)
            if value != fixed:
                flag = _TRUTH_FLAGS.get(key) or _SETTINGS_FLAGS[key]
                if isinstance(fixed, bool):
                    raise ValueError(
                        f"--protocol {protocol} ({p.whose}) scores {'with' if fixed else 'without'} {flag}: "
                        "leave out one of them"
                    )
                shown = f"{fixed:g}" if isinstance(fixed, float) else fixed
                raise ValueError(
                    f"--protocol {protocol} ({p.whose}) scores with {flag} {shown}; "
                    f"{flag} {value} is another protocol: leave out one of them"
                )
        truth, settings = p.truth, p.settings
    if gt_file is not None:
        truth = TruthSpec(FROM_FILE, file=gt_file, exported_for=exported_for if exported_for is not None else protocol)
    return truth, settings


def file_protocol(record: GtRecord | None, given: str | None, path: Path) -> str | None:
    """The protocol an exported ``gt_depths`` file holds the truth of (:func:`choose`'s
    ``exported_for``), checked against the one ``given`` (``--protocol``): a protocol whose
    truth is the file's is taken (``semidepth`` and ``eigen_benchmark`` share the annotated
    maps), one of another truth is refused. None for a file without a record.

    Raises:
        KittiFormatError: the record names no known protocol, or another truth than that protocol's.
        ValueError: ``given`` scores another truth than the file holds.
    """
    if record is None:
        return None
    if record.protocol not in PROTOCOLS or truth_record(PROTOCOLS[record.protocol].truth) != record.truth:
        raise KittiFormatError(
            path,
            f"was exported for protocol {record.protocol!r} with truth {record.truth}; "
            f"expected one of {PROTOCOL_NAMES} with its own truth",
        )
    if given in PROTOCOLS and truth_record(PROTOCOLS[given].truth) != record.truth:
        raise ValueError(
            f"{path} holds {record.protocol}'s truth ({PROTOCOLS[record.protocol].truth.line()}); "
            f"--protocol {given} scores {PROTOCOLS[given].truth.line()}: leave out --protocol, or export its truth"
        )
    return record.protocol


def whose(name: str) -> str:
    """Whose protocol ``name`` is (:func:`protocol_name`'s answer), in a few words."""
    return PROTOCOLS[name].whose if name in PROTOCOLS else "choices of one's own, no published protocol"
