"""``python -m pipelines kitti`` on the real frames of ../shared/kitti_real, at smoke size.

Training on drive 0009's 25 frames (no annotated maps: raw LiDAR targets, no audit), two
steps of a ResNet-18 at 64 x 128; testing on drive 0001's annotated frames 5, 25 and 45 (25
and 45 have no OXTS packet: nothing in the test needs one). The report must show the
network's metrics beside the image-blind baseline's against both truths, and a picture per
held-out frame at the frame's own size. The frames' check before any stage, ``--no-deskew``
and the audit's Table-1 rows on the drive that has annotated maps are tested beside.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import pytest

from pipelines.__main__ import main as pipelines_main
from pipelines.kitti import check_frames, metrics_path
from pipelines.report import audit_table, baseline_line

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "kitti_real"
RAW, ANNOTATED = REAL / "raw", REAL / "data_depth_annotated"
DATE = "2011_09_26"
TRAIN_DRIVE, TEST_DRIVE = f"{DATE}_drive_0009_sync", f"{DATE}_drive_0001_sync"
TEST_FRAMES = (5, 25, 45)
KITTI_SIZE = (1242, 375)  # 2011_09_26's images (width, height)

pytestmark = pytest.mark.skipif(
    not (RAW / DATE / TRAIN_DRIVE).is_dir(), reason=f"the real KITTI frames ({REAL}) are absent"
)


def _split(path: Path, drive: str, frames) -> Path:
    path.write_text("".join(f"{DATE}/{drive} {f:010d} l\n" for f in frames))
    return path


def _args(train: Path, test: Path, out: Path, *more: str) -> list[str]:
    return [
        "kitti",
        "--raw",
        str(RAW),
        "--annotated",
        str(ANNOTATED),
        "--train-split",
        str(train),
        "--test-split",
        str(test),
        "--out",
        str(out),
        "--source",
        "raw",
        "--encoder",
        "resnet18",
        "--steps",
        "2",
        "--batch-size",
        "2",
        "--height",
        "64",
        "--width",
        "128",
        "--jobs",
        "1",
        "--threads",
        "2",
        *more,
    ]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kitti_real")
    train = _split(tmp / "train_files.txt", TRAIN_DRIVE, range(25))
    test = _split(tmp / "test_files.txt", TEST_DRIVE, TEST_FRAMES)
    work = tmp / "run"
    assert pipelines_main(_args(train, test, work)) == 0
    return work


def _row(report: str, heading: str, label: str) -> list[float]:
    """The numbers of the table row starting with ``label`` in the section ``heading``."""
    section = report.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    line = next(ln for ln in section.splitlines() if ln.startswith(f"| {label}"))
    return [float(c) for c in line.strip("|").split("|")[1:]]


def test_report_shows_the_network_beside_the_image_blind_baseline_for_both_truths(run):
    report = (run / "report.md").read_text()
    folder = run.parent.name  # the splits' folder: the title and the headings name the splits used
    assert report.startswith(
        f"# SemiDepth on KITTI: trained on {folder}/train_files.txt, tested on {folder}/test_files.txt\n"
    )
    for protocol, truth, words in (("semidepth", "annotated", "the annotated maps"), ("eigen", "lidar", "raw LiDAR")):
        heading = next(
            h
            for h in re.findall(r"^## (.*)$", report, re.M)
            if h.startswith(f"Evaluation on {folder}/test_files.txt against " + words)
        )
        assert f"(protocol {protocol}" in heading
        net = json.loads(metrics_path(run, protocol).read_text())
        blind = json.loads(metrics_path(run, protocol, "image_blind").read_text())
        assert net["protocol"]["ground_truth"] == blind["protocol"]["ground_truth"] == truth
        assert net["protocol"]["name"] == blind["protocol"]["name"] == protocol
        assert net["images"] == blind["images"] == 3  # the three frames, each scored by both
        assert [r["name"] for r in net["per_image"]] == [r["name"] for r in blind["per_image"]]
        network = _row(report, heading, "network, sparse (3 images)")
        baseline = _row(report, heading, "image-blind baseline (3 images)")
        assert network[0] == pytest.approx(net["mean"]["sparse"]["abs_rel"], abs=1e-4)
        assert baseline[0] == pytest.approx(blind["mean"]["sparse"]["abs_rel"], abs=1e-4)
        # The median of 25 frames' LiDAR depth per pixel: ~0.18 on these frames (bench/results/real_learning.md).
        assert 0.12 < baseline[0] < 0.25
        # Two steps learn nothing: the sentence says the network did not beat the baseline, by how much.
        sentence = baseline_line(net["mean"]["sparse"]["abs_rel"], blind["mean"]["sparse"]["abs_rel"], "x").split(
            "x", 1
        )[1]
        assert sentence in report
        assert "did **not** beat the image-blind baseline" in report.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    assert "| paper | 0.078 |" in report  # the paper's row, beside the annotated table only
    assert report.count("| paper |") == 1
    assert "has annotated maps under data_depth_annotated/: the audit runs only where they exist" in report


def test_the_report_s_lidar_table_is_what_semidepth_evaluate_protocol_eigen_scores(run, tmp_path, capsys):
    """The report's LiDAR table is the named protocol's (eigen: monodepth2's exported truth), not
    the pixel-centre truth: the same number as ``semidepth evaluate --protocol eigen`` on the model."""
    from semidepth.cli import main as semidepth_main

    test = run.parent / "test_files.txt"
    for protocol in ("semidepth", "eigen"):
        out = tmp_path / f"{protocol}.json"
        assert (
            semidepth_main(
                [
                    "evaluate",
                    "--checkpoint",
                    str(run / "run" / "depth_net.pt"),
                    "--raw",
                    str(RAW),
                    "--annotated",
                    str(ANNOTATED),
                    "--split",
                    str(test),
                    "--protocol",
                    protocol,
                    "--out",
                    str(out),
                    "--quiet",
                ]
            )
            == 0
        )
        alone = json.loads(out.read_text())["mean"]["sparse"]["abs_rel"]
        reported = json.loads(metrics_path(run, protocol).read_text())["mean"]["sparse"]["abs_rel"]
        assert reported == pytest.approx(alone, rel=1e-9)
    capsys.readouterr()
    report = (run / "report.md").read_text()
    assert "pixel centres" not in report and "Protocol `eigen` (monodepth2's eigen)" in report


def test_held_out_pictures_at_the_frame_s_own_size(run):
    report = (run / "report.md").read_text()
    for frame in TEST_FRAMES:
        name = f"heldout_{DATE}_{TEST_DRIVE}_{frame}_l.png"
        assert f"]({name})" in report
        picture = cv2.imread(str(run / name))
        assert picture.shape == (4 * KITTI_SIZE[1], KITTI_SIZE[0], 3)  # input, prediction, truth, error, stacked
        truth_panel = picture[2 * KITTI_SIZE[1] : 3 * KITTI_SIZE[1]]
        grey = (truth_panel == 153).all(axis=2).mean()
        assert 0.3 < grey < 0.95  # the sparse truth: points drawn, grey where there are none
    assert (run / "learning.png").stat().st_size > 10_000


def test_workers_default_to_none_on_a_cpu_and_threads_reach_the_run(run):
    from semidepth.train.runtime import auto_workers

    config = json.loads((run / "run" / "config.json").read_text())
    assert config["threads"] == 2 and config["encoder"] == "resnet18" and config["max_steps"] == 2
    assert (
        config["workers"] is None and auto_workers("cpu", 2) == 0
    )  # left to the trainer: no DataLoader worker on a CPU


def test_a_split_no_stage_can_use_stops_in_one_line_before_any_stage(tmp_path, capsys):
    train = _split(
        tmp_path / "train.txt", TEST_DRIVE, (25, 45)
    )  # no OXTS packet: not projected with motion compensation
    test = _split(tmp_path / "test.txt", TEST_DRIVE, (5,))
    out = tmp_path / "run"
    assert pipelines_main(_args(train, test, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"{train}: project can use none of its 2 frames (not: no OXTS packet 2; --no-deskew keeps" in err[0]
    assert not out.exists()  # nothing written
    # --no-deskew keeps them: the project and the raw cache can use both.
    assert check_frames(RAW, ANNOTATED, train, test, "raw", False, 2) == {"project": 2, "cache raw": 2, "evaluate": 1}


def test_a_training_cache_smaller_than_one_batch_stops_in_one_line(tmp_path, capsys):
    train = _split(tmp_path / "train.txt", TRAIN_DRIVE, range(3))
    test = _split(tmp_path / "test.txt", TEST_DRIVE, (5,))
    assert pipelines_main(_args(train, test, tmp_path / "run", "--batch-size", "4")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{train}: the training cache would hold 3 samples, fewer than one batch of 4" in err[0], (
        err
    )
    # The test frames without annotated maps count as not usable by evaluate, with their reason.
    with pytest.raises(ValueError, match=r"evaluate can use none of its 1 frames \(not: no annotated map 1\)"):
        check_frames(RAW, ANNOTATED, train, _split(tmp_path / "t2.txt", TEST_DRIVE, (0,)), "raw", None, 2)


def test_no_deskew_projects_and_audits_the_frames_without_an_oxts_packet(tmp_path):
    train = _split(tmp_path / "train.txt", TEST_DRIVE, TEST_FRAMES)
    test = _split(tmp_path / "test.txt", TEST_DRIVE, (5,))
    work = tmp_path / "run"
    assert pipelines_main(_args(train, test, work, "--no-deskew", "--only", "project", "audit")) == 0
    projected = work / "projected" / TEST_DRIVE / "proj_depth" / "velodyne_raw"
    assert json.loads((projected / "meta.json").read_text())["deskew"] is False
    assert {p.name for p in (projected / "image_02").iterdir()} >= {f"{f:010d}.png" for f in TEST_FRAMES}
    report = work / "audit" / TEST_DRIVE / "proj_depth" / "occlusion_flags" / "report.json"
    doc = json.loads(report.read_text())
    assert {(g["cam"], g["deskew"], g["frames"]) for g in doc["summary"]} == {(2, False, 3), (3, False, 3)}
    table = audit_table({TEST_DRIVE: report})
    rows = [ln for ln in table.splitlines() if ln.startswith(f"| {TEST_DRIVE} | 2 | False | 3 |")]
    assert len(rows) == 1
    abs_rel = float(rows[0].split("|")[6])
    assert abs_rel == pytest.approx(next(g["abs_rel"] for g in doc["summary"] if g["cam"] == 2), abs=1e-4)
    assert 0 < abs_rel < 0.05  # raw LiDAR agrees with the annotated maps to a few percent (the paper's row: 0.010)
    assert table.splitlines()[-1].startswith("| paper (Eigen, raw LiDAR) |")


def test_audit_table_pools_drives_by_frames(tmp_path):
    def report(name: str, frames: int, abs_rel: float, points: int, overlap: float, artifacts: float) -> Path:
        group = {
            "cam": 2,
            "deskew": True,
            "frames": frames,
            "n_points": points,
            "overlap_fraction": overlap,
            "abs_rel": abs_rel,
            "sq_rel": 0.1,
            "rmse": 1.0,
            "rmse_log": 0.05,
            "a1": 0.99,
            "a2": 0.995,
            "a3": 0.999,
            "artifact_fraction": artifacts,
        }
        path = tmp_path / f"{name}.json"
        path.write_text(
            json.dumps(
                {
                    "summary": [group],
                    "paper_raw_lidar_row": {
                        "overlap_fraction": 0.5489,
                        "abs_rel": 0.010,
                        "sq_rel": 0.126,
                        "rmse": 1.209,
                        "rmse_log": 0.054,
                        "a1": 0.993,
                        "a2": 0.996,
                        "a3": 0.998,
                    },
                }
            )
        )
        return path

    table = audit_table({"a": report("a", 1, 0.01, 1000, 0.5, 0.02), "b": report("b", 3, 0.03, 3000, 0.6, 0.04)})
    pooled = next(ln for ln in table.splitlines() if ln.startswith("| all 2 drives |")).split("|")
    assert pooled[4].strip() == "4"
    assert float(pooled[6]) == pytest.approx((0.01 + 3 * 0.03) / 4)  # mean over the 4 frames
    overlap = (500 + 1800) / 4000
    assert pooled[5].strip() == f"{100 * overlap:.2f}%"
    assert pooled[-2].strip() == f"{100 * (500 * 0.02 + 1800 * 0.04) / 2300:.2f}%"  # artifacts pooled over the overlap
    with pytest.raises(ValueError, match="at least one audit report"):
        audit_table({})


def test_baseline_line_says_by_how_much():
    assert baseline_line(0.144, 0.180, "the annotated maps") == (
        "Against the annotated maps, the network's Abs Rel 0.144 is 20% below the image-blind baseline's 0.180: "
        "it learned depth from the image beyond the scene's average layout."
    )
    assert "did **not** beat the image-blind baseline's 0.180 (10% above it)" in baseline_line(0.198, 0.180, "x")
    with pytest.raises(ValueError, match="positive Abs Rel"):
        baseline_line(float("nan"), 0.18, "x")
