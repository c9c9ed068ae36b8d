"""The audit's overlay: every mark it draws is named in its legend, drawn there as in the picture."""

from __future__ import annotations

import numpy as np

from kittiprep.agreement import AGREES, FARTHER, NEARER, UNSUPPORTED
from kittiprep.audit.figures import ARTIFACT_COLOUR, LEGEND, LEGEND_ROW, NEARER_COLOUR, overlay_figure
from kittiprep.io.images import read_rgb, write_rgb


def test_the_overlay_s_legend_names_every_mark_it_draws(tmp_path):
    image = tmp_path / "image.png"
    write_rgb(image, np.full((60, 400, 3), 90, np.uint8))
    raw = np.zeros((60, 400), np.float32)
    classes = np.zeros((60, 400), np.uint8)
    for k, (kind, depth) in enumerate(((AGREES, 5.0), (UNSUPPORTED, 20.0), (FARTHER, 10.0), (NEARER, 40.0))):
        raw[40, 60 + 80 * k], classes[40, 60 + 80 * k] = depth, kind
    out = tmp_path / "overlay.png"
    overlay_figure(out, image, raw, classes, "frame 5")
    picture = read_rgb(out)
    assert picture.shape == (60 + LEGEND_ROW * len(LEGEND) + 4, 400, 3)  # the picture, then its legend
    drawn = {int(c) for c in np.unique(classes[raw > 0])}
    # Every class drawn has its line (agreeing points: the depth colours).
    assert drawn <= {AGREES, *(k for k, _ in LEGEND if k != "depth")}
    legend = picture[60:]
    for i, (kind, _) in enumerate(LEGEND):
        row = legend[LEGEND_ROW * i + 2 : LEGEND_ROW * (i + 1) + 2, :36]
        if kind == FARTHER:
            assert (row == ARTIFACT_COLOUR).all(axis=2).any()
        elif kind == NEARER:
            assert (row == NEARER_COLOUR).all(axis=2).any()
        else:
            assert len({tuple(p) for p in row.reshape(-1, 3)}) > 10  # the colour ramp, bright or dimmed
