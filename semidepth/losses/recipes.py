"""Training recipes: the paper's as we read it, and the authors' released code's
(``jahaniam/semiDepth``), which differ in five ingredients, each an option of ``semidepth
train`` (the target resize: of ``cache --target-resize``):

===================  ======================  =====================================
ingredient           ``paper``               ``released``
===================  ======================  =====================================
LiDAR weight l3      150 (the paper)         15 (``lidar_weight`` of the code)
census               ``mean``                ``unflow``
smoothness           ``paper``               ``released``
supervision          ``upsample-prediction`` ``downsample-target``
target resize        ``zbuffer``             ``nearest``
===================  ======================  =====================================

``paper`` is the paper's text where it speaks and this project's choice where it is silent.
The formulas are in :mod:`semidepth.losses.photometric`, ``.total`` and :mod:`kitbase.resize`;
the weights both share are :class:`semidepth.losses.total.LossWeights`.
This module is the one home of the ingredients' defaults.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from kitbase.errors import check_choice
from kitbase.resize import TARGET_RESIZES as TARGET_RESIZE

CENSUS = ("mean", "unflow")
SMOOTHNESS = ("paper", "released")
SUPERVISION = ("upsample-prediction", "downsample-target")
INGREDIENTS = ("lidar_weight", "census", "smoothness", "supervision", "target_resize")
CHOICES = {"census": CENSUS, "smoothness": SMOOTHNESS, "supervision": SUPERVISION, "target_resize": TARGET_RESIZE}


def check_ingredient(owner: str, name: str, value: object) -> None:
    """Raise ``ValueError("<owner>.<name>: expected ..., got ...")`` unless ``value`` is a finite
    LiDAR weight >= 0 or one of the ingredient's choices (an unknown ``name`` too)."""
    if name == "lidar_weight":
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{owner}.lidar_weight: expected a finite number >= 0, got {value!r}")
        return
    if name not in CHOICES:
        raise ValueError(f"{owner}: {name!r} is not an ingredient; expected one of {INGREDIENTS}")
    check_choice(f"{owner}.{name}", value, CHOICES[name])


@dataclass(frozen=True)
class LossFormulas:
    """Which formula each loss ingredient uses: :data:`CENSUS`, :data:`SMOOTHNESS`, :data:`SUPERVISION`."""

    census: str
    smoothness: str
    supervision: str

    def __post_init__(self) -> None:
        for name in ("census", "smoothness", "supervision"):
            check_ingredient("LossFormulas", name, getattr(self, name))


@dataclass(frozen=True)
class Recipe:
    """One value of every ingredient (``target_resize``: how the cache's targets were resized)."""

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
    """Recipe ``name`` with the ingredients ``given`` (``{ingredient: value or None}``) not None
    in place of its own, each checked (``owner`` names the holder in the errors)."""
    if not isinstance(name, str) or name not in RECIPES:
        raise ValueError(f"{owner}.recipe: expected one of {tuple(RECIPES)}, got {name!r}")
    values = RECIPES[name].ingredients() | {k: v for k, v in given.items() if v is not None}
    for ingredient, value in values.items():  # an unknown name given is refused here too
        check_ingredient(owner, ingredient, value)
    formulas = LossFormulas(census=values["census"], smoothness=values["smoothness"], supervision=values["supervision"])
    return Recipe(name, float(values["lidar_weight"]), formulas, values["target_resize"])
