"""The ablation's rows, claims and budget: what is compared, importable without the
pipeline's dependencies (the GPU script ``bench/gpu/ablation_gpu.py`` runs where neither
open3d nor joblib is installed).

See :mod:`pipelines.ablation` for the table of rows and what ``audited`` means.
"""

from __future__ import annotations

from dataclasses import dataclass

from semidepth.train.presets import ABLATION, Preset


@dataclass(frozen=True)
class Claim:
    """``better`` beats ``worse`` (row names), as the paper says or as a question asks."""

    text: str
    better: str
    worse: str


@dataclass(frozen=True)
class Row:
    """One configuration of the ablation.

    Attributes:
        name: the row's name in the tables.
        source: the cache's target source (``annotated``, ``raw`` or ``audited``).
        mode: ``semi``, ``unsupervised`` or ``supervised`` (``semidepth train --mode``).
        use_lr: the left-right consistency term.
        recipe: ``paper`` or ``released`` (:mod:`semidepth.losses.recipes`); its target
            resize picks the cache.
    """

    name: str
    source: str
    mode: str
    use_lr: bool
    recipe: str

    @property
    def cache_key(self) -> str:
        from semidepth.losses.recipes import RECIPES

        return f"{self.source}-{RECIPES[self.recipe].target_resize}"


ROWS = (
    Row("unsupervised", "annotated", "unsupervised", True, "paper"),
    Row("supervised", "annotated", "supervised", True, "paper"),
    Row("raw+lr", "raw", "semi", True, "paper"),
    Row("annotated", "annotated", "semi", False, "paper"),
    Row("annotated+lr", "annotated", "semi", True, "paper"),
    Row("annotated+lr (released)", "annotated", "semi", True, "released"),
    Row("audited+lr", "audited", "semi", True, "paper"),
)
ROW = {r.name: r for r in ROWS}
CLAIMS = (
    Claim("semi-supervised beats unsupervised (Table 1)", "annotated+lr", "unsupervised"),
    Claim("semi-supervised beats supervised (Table 1)", "annotated+lr", "supervised"),
    Claim("annotated maps beat raw LiDAR as targets (Table 2)", "annotated+lr", "raw+lr"),
    Claim("the left-right consistency term helps (Table 2)", "annotated+lr", "annotated"),
    Claim("density vs artifacts: removing raw LiDAR's artifacts helps", "audited+lr", "raw+lr"),
    Claim("density vs artifacts: annotated maps beat artifact-free raw LiDAR", "annotated+lr", "audited+lr"),
    Claim("not a claim: the released code's recipe beats the paper's", "annotated+lr (released)", "annotated+lr"),
)
CURVE_ROWS = ("annotated+lr", "unsupervised")


BUDGET = ABLATION  # what every run trains on the CPU: the trainer's ``ablation`` preset


def run_name(row: str, seed: int) -> str:
    """The stage (and run folder) name of one row x seed: no spaces or brackets."""
    return f"{row.replace(' (', '-').replace(')', '')}-seed{seed}"


def train_options(row: Row, seed: int, steps: int, val_every: int, budget: Preset = BUDGET) -> dict:
    """The ``semidepth.train.config.TrainConfig`` fields one run of ``row`` sets (paths and
    logging apart): the budget's (the ``ablation`` preset, or it with fields overridden), the
    row's mode, left-right term and recipe, ``steps`` and the seed; the same for the CPU
    pipeline and the GPU script."""
    return budget.options() | dict(max_steps=steps, seed=seed, mode=row.mode, use_lr=row.use_lr, recipe=row.recipe,
                                   val_every=val_every)
