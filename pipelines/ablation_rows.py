"""The ablation's rows, claims and budget, importable where neither open3d nor joblib is."""

from __future__ import annotations

from dataclasses import dataclass

from semidepth.train.config import ABLATION, Preset


@dataclass(frozen=True)
class Claim:
    """``better`` beats ``worse`` (row names), as the paper says or as a question asks."""

    text: str
    better: str
    worse: str


@dataclass(frozen=True)
class Row:
    """One configuration; the ``recipe``'s target resize picks its cache unless ``--target-resize`` says another."""

    name: str
    source: str
    mode: str
    use_lr: bool
    recipe: str

    def target_resize(self, rule: str | None = None) -> str:
        """The rule its cache's targets are resized by: ``rule``, or the recipe's when None."""
        from semidepth.losses.recipes import RECIPES

        return RECIPES[self.recipe].target_resize if rule is None else rule

    def cache_key(self, rule: str | None = None) -> str:
        """The name of its training cache: ``<source>-<resize rule>``."""
        return f"{self.source}-{self.target_resize(rule)}"


ROWS = (
    Row("unsupervised", "annotated", "unsupervised", True, "paper"),
    Row("supervised", "annotated", "supervised", True, "paper"),
    Row("raw+lr", "raw", "semi", True, "paper"),
    Row("annotated", "annotated", "semi", False, "paper"),
    Row("annotated+lr", "annotated", "semi", True, "paper"),
    Row("annotated+lr (released)", "annotated", "semi", True, "released"),
    Row("audited+lr", "audited", "semi", True, "paper"),
)
# ``--study density``: four targets, all else the same (semi, left-right term, released recipe).
DENSITY_ROWS = tuple(
    Row(f"{s}+lr (released)", s, "semi", True, "released") for s in ("raw", "audited", "filtered", "annotated")
)
_RAW, _AUDITED, _FILTERED, _ANNOTATED = (r.name for r in DENSITY_ROWS)
ROW = {r.name: r for r in ROWS + DENSITY_ROWS}
CLAIMS = (
    Claim("semi-supervised beats unsupervised (Table 1)", "annotated+lr", "unsupervised"),
    Claim("semi-supervised beats supervised (Table 1)", "annotated+lr", "supervised"),
    Claim("annotated maps beat raw LiDAR as targets (Table 2)", "annotated+lr", "raw+lr"),
    Claim("the left-right consistency term helps (Table 2)", "annotated+lr", "annotated"),
    Claim("density vs artifacts: removing raw LiDAR's artifacts helps", "audited+lr", "raw+lr"),
    Claim("density vs artifacts: annotated maps beat artifact-free raw LiDAR", "annotated+lr", "audited+lr"),
    Claim("not a claim: the released code's recipe beats the paper's", "annotated+lr (released)", "annotated+lr"),
)
DENSITY_CLAIMS = (
    Claim("do artifacts hurt? raw LiDAR without the audit's artifacts beats raw LiDAR", _AUDITED, _RAW),
    Claim("is density what annotated maps add? annotated maps beat artifact-free raw LiDAR", _ANNOTATED, _AUDITED),
    Claim("does the filter help without annotations? filtered raw LiDAR beats raw LiDAR", _FILTERED, _RAW),
)
CURVE_ROWS = ("annotated+lr", "unsupervised")


@dataclass(frozen=True)
class Study:
    """What one ablation compares: its rows, the claims tested on them, the learning curve's rows."""

    name: str
    rows: tuple[Row, ...]
    claims: tuple[Claim, ...]
    curve_rows: tuple[str, ...]

    def __post_init__(self) -> None:
        names = {r.name for r in self.rows}
        for c in self.claims:
            if outside := sorted({c.better, c.worse} - names):
                raise ValueError(f"study {self.name!r}: claim {c.text!r} names rows outside the study: {outside}")
        if outside := sorted(set(self.curve_rows) - names):
            raise ValueError(f"study {self.name!r}: curve rows outside the study: {outside}")


STUDIES = {
    "paper": Study("paper", ROWS, CLAIMS, CURVE_ROWS),
    "density": Study("density", DENSITY_ROWS, DENSITY_CLAIMS, (_RAW, _ANNOTATED)),
}


BUDGET = ABLATION  # what every run trains on the CPU: the trainer's ``ablation`` preset


def run_name(row: str, seed: int) -> str:
    """The stage (and run folder) name of one row x seed: no spaces or brackets."""
    return f"{row.replace(' (', '-').replace(')', '')}-seed{seed}"


def train_options(
    row: Row, seed: int, steps: int, val_every: int, budget: Preset = BUDGET, target_resize: str | None = None
) -> dict:
    """The TrainConfig fields one run of ``row`` sets (paths and logging apart), on the CPU as on the GPU."""
    rule = row.target_resize(target_resize)
    run = dict(max_steps=steps, seed=seed, mode=row.mode, use_lr=row.use_lr, recipe=row.recipe, val_every=val_every)
    return budget.options() | run | dict(target_resize=rule)
