"""Training recipes: the paper's as we read it, and the authors' released code's.

Reading the authors' released TF1 code (``jahaniam/semiDepth``) against the paper
finds five places where the code trains something other than the paper's text says (or
where the paper is silent and our choice differs from the code's). Each is an
*ingredient* with its own option of ``semidepth train`` (and, for the target resize,
of the cache stage, ``cache --target-resize``); a recipe names one value of each:

===================  ======================  =====================================
ingredient           ``paper``               ``released``
===================  ======================  =====================================
LiDAR weight l3      150 (the paper)         15 (``lidar_weight`` of the code)
census               ``mean``                ``unflow``
smoothness           ``paper``               ``released``
supervision          ``upsample-prediction`` ``downsample-target``
target resize        ``zbuffer``             ``nearest``
===================  ======================  =====================================

Why each matters (measured at 128 x 256 on the synthetic world):

- **LiDAR weight**: with 150 the supervised term is ~99% of the gradient norm at step 0
  and still ~97-99% after 90 steps; the photometric term contributes 1-4%.
- **Census**: the code's UnFlow ternary loss sums the soft Hamming distance over the 8
  neighbours, applies a Charbonnier ``(x^2 + 0.001^2)^0.45`` and masks a 1-pixel border;
  ``mean`` averages over the neighbours instead, 6.6-7.0x smaller on the same images, so
  census (which dominates the code's photometric loss: 0.150 vs 0.036 for 0.85 DSSIM
  at the true depth) is nearly absent there. See :mod:`semidepth.losses.photometric`.
- **Smoothness**: the code uses 3x3 Sobel gradients of rho and of the image (channels
  summed), divides scale s by 2^s and, through a list-indexing slip, only ever uses the
  x terms; ``paper`` is the paper's formula with forward differences and no 2^s. See
  :mod:`semidepth.losses.smoothness`.
- **Supervision per scale**: the code downsamples the target to each scale (nearest) and
  masks rho > 0.01; ``upsample-prediction`` compares every scale's upsampled prediction
  with the full-resolution target. See :mod:`semidepth.losses.supervised`.
- **Target resize** (a property of the cache, checked by ``semidepth train``): our
  z-buffer keeps every LiDAR point, ~45-60% of the pixels carry a target at 128 x 256;
  the code samples the nearest neighbour (~20%, the annotated maps' own density). See
  :mod:`kitbase.resize`.

``paper`` is the paper's text where it speaks and this project's earlier choice where it
is silent (census normalisation, supervision per scale, target resize). The weights l1,
l2, l4 and a1-a3 are the same in both and live in
:class:`semidepth.losses.total.LossWeights`. This module is the one home of the
ingredients' defaults: everything else (LossWeights, TrainConfig, the CLI) reads them here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from kitbase.resize import TARGET_RESIZES as TARGET_RESIZE

CENSUS = ("mean", "unflow")
SMOOTHNESS = ("paper", "released")
SUPERVISION = ("upsample-prediction", "downsample-target")
INGREDIENTS = ("lidar_weight", "census", "smoothness", "supervision", "target_resize")
_CHOICES = {"census": CENSUS, "smoothness": SMOOTHNESS, "supervision": SUPERVISION, "target_resize": TARGET_RESIZE}


def check_ingredient(owner: str, name: str, value: object) -> None:
    """The one check of an ingredient's value: a finite LiDAR weight >= 0, or one of the
    ingredient's choices. Every holder of ingredients (LossFormulas, Recipe, the trainer's
    config through :func:`resolve_recipe`) calls it.

    Raises:
        ValueError: ``"<owner>.<name>: expected ..., got ..."``; an unknown ``name`` too.
    """
    if name == "lidar_weight":
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{owner}.lidar_weight: expected a finite number >= 0, got {value!r}")
        return
    if name not in _CHOICES:
        raise ValueError(f"{owner}: {name!r} is not an ingredient; expected one of {INGREDIENTS}")
    if value not in _CHOICES[name]:
        raise ValueError(f"{owner}.{name}: expected one of {_CHOICES[name]}, got {value!r}")


@dataclass(frozen=True)
class LossFormulas:
    """Which formula each loss ingredient uses (see the module docstring).

    Attributes:
        census: ``"mean"`` (soft Hamming distance averaged over the 8 neighbours) or
            ``"unflow"`` (summed, Charbonnier, 1-pixel border masked).
        smoothness: ``"paper"`` (forward differences, x and y) or ``"released"`` (Sobel,
            / 2^s, x terms only: the released code's slip).
        supervision: ``"upsample-prediction"`` or ``"downsample-target"`` (nearest, rho > 0.01).
    """

    census: str
    smoothness: str
    supervision: str

    def __post_init__(self) -> None:
        for name in ("census", "smoothness", "supervision"):
            check_ingredient("LossFormulas", name, getattr(self, name))


@dataclass(frozen=True)
class Recipe:
    """One value of every ingredient.

    Attributes:
        name: ``"paper"`` or ``"released"``.
        lidar_weight: l3, the weight of the supervised LiDAR term.
        formulas: the loss formulas.
        target_resize: how the cache's sparse targets were brought to its resolution
            (``cache --target-resize``).
    """

    name: str
    lidar_weight: float
    formulas: LossFormulas
    target_resize: str

    def __post_init__(self) -> None:
        check_ingredient("Recipe", "lidar_weight", self.lidar_weight)
        if not isinstance(self.formulas, LossFormulas):
            raise ValueError(f"Recipe.formulas: expected LossFormulas, got {type(self.formulas).__name__}")
        check_ingredient("Recipe", "target_resize", self.target_resize)

    def ingredients(self) -> dict[str, object]:
        """``{ingredient: value}`` for every name in :data:`INGREDIENTS` (flat, JSON-ready)."""
        return {"lidar_weight": float(self.lidar_weight), **asdict(self.formulas), "target_resize": self.target_resize}


PAPER = Recipe("paper", 150.0, LossFormulas("mean", "paper", "upsample-prediction"), "zbuffer")
RELEASED = Recipe("released", 15.0, LossFormulas("unflow", "released", "downsample-target"), "nearest")
RECIPES: dict[str, Recipe] = {r.name: r for r in (PAPER, RELEASED)}


def resolve_recipe(name: object, given: dict[str, object], owner: str = "recipe") -> Recipe:
    """Recipe ``name`` with the ingredients ``given`` (those not None) in place of its own.

    Args:
        name: a key of :data:`RECIPES`.
        given: ``{ingredient: value or None}``, names from :data:`INGREDIENTS`.
        owner: who holds the values, for the error messages (e.g. ``"TrainConfig"``).

    Returns:
        The resolved :class:`Recipe` (its name is ``name``); every ingredient checked by
        :func:`check_ingredient`.

    Raises:
        ValueError: an unknown recipe or ingredient, or a value out of its range.
    """
    if not isinstance(name, str) or name not in RECIPES:
        raise ValueError(f"{owner}.recipe: expected one of {tuple(RECIPES)}, got {name!r}")
    values = RECIPES[name].ingredients() | {k: v for k, v in given.items() if v is not None}
    for ingredient, value in values.items():  # an unknown name given is refused here too
        check_ingredient(owner, ingredient, value)
    formulas = LossFormulas(census=values["census"], smoothness=values["smoothness"], supervision=values["supervision"])
    return Recipe(name, float(values["lidar_weight"]), formulas, values["target_resize"])
