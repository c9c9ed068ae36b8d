"""The stage runner: skip when complete and newer than inputs, rerun alone, redo on change."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from pipelines.stages import Pipeline, Stage, StageRefused


def _pipeline(work, calls, source, params=None):
    def make(name, text):
        def run():
            calls.append(name)
            (work / f"{name}.txt").write_text(text)

        return run

    return Pipeline(
        work,
        [
            Stage("a", make("a", "A"), (work / "a.txt",), inputs=(source,), params=params or {"k": 1}),
            Stage("b", make("b", "B"), (work / "b.txt",), after=("a",)),
        ],
    )


def test_runs_once_then_skips(tmp_path):
    source = tmp_path / "source.txt"
    source.write_text("x")
    calls = []
    _pipeline(tmp_path, calls, source).run(log=lambda s: None)
    assert calls == ["a", "b"]
    _pipeline(tmp_path, calls, source).run(log=lambda s: None)
    assert calls == ["a", "b"]


def test_redo_on_newer_input_changed_params_missing_output(tmp_path):
    """A changed input or setting would replace an earlier run's output: refused in one line naming
    the change, done when asked (``restart``); a missing output is made again unasked."""
    source = tmp_path / "source.txt"
    source.write_text("x")
    calls = []
    _pipeline(tmp_path, calls, source).run(log=lambda s: None)
    future = time.time() + 5
    os.utime(source, (future, future))
    with pytest.raises(
        StageRefused, match=rf"^{tmp_path / 'a.txt'}: stage 'a': input newer: {source}; .* rerun with --restart"
    ):
        _pipeline(tmp_path, calls, source).run(log=lambda s: None)
    assert calls == ["a", "b"] and (tmp_path / "a.txt").read_text() == "A"
    _pipeline(tmp_path, calls, source).run(log=lambda s: None, restart=True)
    assert calls == ["a", "b", "a", "b"]  # the newer input redoes a, and b follows its upstream
    os.utime(source, (time.time() - 100, time.time() - 100))
    calls.clear()
    with pytest.raises(StageRefused, match=r"stage 'a': settings changed \(k 1 -> 2\)"):
        _pipeline(tmp_path, calls, source, params={"k": 2}).run(log=lambda s: None)
    assert calls == []
    _pipeline(tmp_path, calls, source, params={"k": 2}).run(log=lambda s: None, restart=True)
    assert calls[0] == "a"
    calls.clear()
    (tmp_path / "b.txt").unlink()
    _pipeline(tmp_path, calls, source, params={"k": 2}).run(log=lambda s: None)
    assert calls == ["b"]


def test_an_interrupted_stage_is_continued_and_only_a_restart_clears_it(tmp_path):
    """A stage stopped part-way keeps what it made: the rerun continues it (its own resumption finds
    the work), and with other settings is refused; only ``restart`` removes its ``clear`` paths."""
    work = tmp_path / "work"
    seen = []

    def stage(params, stop):
        def run():
            made = work / "part.txt"
            seen.append(made.read_text() if made.exists() else None)
            made.parent.mkdir(exist_ok=True)
            made.write_text("half")
            if stop:
                raise KeyboardInterrupt
            (work / "out.txt").write_text("whole")

        return Pipeline(work, [Stage("t", run, (work / "out.txt",), params=params, clear=(work / "part.txt",))])

    with pytest.raises(KeyboardInterrupt):
        stage({"lr": 1}, stop=True).run(log=lambda s: None)
    lines = []
    with pytest.raises(StageRefused, match=r"part.txt: stage 't': interrupted with other settings \(lr 1 -> 2\)"):
        stage({"lr": 2}, stop=False).run(log=lines.append)
    stage({"lr": 1}, stop=False).run(log=lines.append)
    assert lines[0] == "[t] running (interrupted: continuing it)" and seen == [None, "half"]
    stage({"lr": 2}, stop=False).run(log=lines.append, restart=True)
    assert seen == [None, "half", None]  # cleared before it ran again
    assert lines[-2].startswith("[t] running (settings changed (lr 1 -> 2); redone from scratch)")


def test_only_and_force(tmp_path):
    source = tmp_path / "source.txt"
    source.write_text("x")
    calls = []
    _pipeline(tmp_path, calls, source).run(log=lambda s: None)
    _pipeline(tmp_path, calls, source).run(only=["b"], force=True, log=lambda s: None)
    assert calls == ["a", "b", "b"]
    with pytest.raises(ValueError, match="unknown stages"):
        _pipeline(tmp_path, calls, source).run(only=["zzz"])


def test_definition_errors(tmp_path):
    with pytest.raises(ValueError, match="not defined before it"):
        Pipeline(tmp_path, [Stage("b", lambda: None, (), after=("a",))])


def test_demo_pipeline_shape(tmp_path):
    from pipelines.demo import build
    from semidepth.train.config import DEMO

    p = build(tmp_path, DEMO.with_overrides(max_steps=10, batch_size=2), jobs=1)
    assert [s.name for s in p.stages] == [
        "synth",
        "project",
        "audit",
        "cache",
        "cache-val",
        "train",
        "evaluate",
        "baseline",
        "report",
    ]
    assert all(not p.is_complete(s)[0] for s in p.stages)
    stages = {s.name: s for s in p.stages}
    assert stages["baseline"].after == ("project",) and stages["report"].after == ("audit", "evaluate", "baseline")


def test_ablation_pipeline_builds(tmp_path):
    from pipelines import ablation

    args = ablation.parse_args(
        [
            "--out",
            str(tmp_path),
            "--train-drives",
            "2",
            "--frames",
            "12",
            "--test-drives",
            "1",
            "--test-frames",
            "12",
            "--steps",
            "8",
            "--batch",
            "2",
            "--height",
            "64",
            "--width",
            "128",
            "--seeds",
            "0",
            "1",
            "2",
            "--curve-seeds",
            "0",
            "--curve-steps",
            "16",
            "--curve-every",
            "4",
            "--threads",
            "1",
            "--jobs",
            "1",
        ]
    )
    p = ablation.build(args)
    stages = {s.name: s for s in p.stages}
    names = list(stages)
    assert names[:4] == ["synth", "split", "project", "audit"] and names[-1] == "table"
    caches = [
        "cache-annotated-zbuffer",
        "cache-annotated-nearest",
        "cache-audited-zbuffer",
        "cache-raw-zbuffer",
        "artifact-share",
        "cache-val",
    ]
    assert names[4:10] == caches
    # Every LiDAR cache is built after the annotated one (its frames) and the audit (its flags).
    assert all(stages[c].after == ("cache-annotated-zbuffer", "audit") for c in caches[1:4])
    trained = ablation.training_stages(p)
    assert trained[:2] == ["curve-annotated+lr-seed0", "curve-unsupervised-seed0"] and len(trained) == 2 + 7 * 3
    assert stages["table"].after == (*trained, "artifact-share")
    # Seeds outermost: the first seven runs are every row at seed 0.
    assert trained[2:9] == [ablation.run_name(r.name, 0) for r in ablation.STUDIES["paper"].rows]
    released, paper = stages["annotated+lr-released-seed1"], stages["annotated+lr-seed1"]
    assert released.after[0] == "cache-annotated-nearest" and released.params["recipe"] == "released"
    assert paper.after[0] == "cache-annotated-zbuffer" and paper.params["recipe"] == "paper"
    assert (
        stages["annotated-seed2"].params["use_lr"] is False
        and stages["unsupervised-seed0"].params["mode"] == "unsupervised"
    )
    assert stages["audited+lr-seed0"].after[0] == "cache-audited-zbuffer"
    assert (
        stages["curve-unsupervised-seed0"].params["max_steps"] == 16
        and stages["curve-unsupervised-seed0"].params["val_every"] == 4
    )
    assert paper.params["max_steps"] == 8 and paper.params["val_every"] == 2
    assert paper.params["target_resize"] == "zbuffer" and released.params["target_resize"] == "nearest"
    assert all(not p.is_complete(s)[0] for s in p.stages)


def test_ablation_target_resize_and_density_study(tmp_path):
    """``--target-resize`` builds every row's cache (and trains every run) with one rule; ``--study density``
    trains the four target sources, the filtered one from ``project --filter-occlusions``' maps."""
    from pipelines import ablation

    base = ["--out", str(tmp_path), "--steps", "8", "--seeds", "0", "1", "--curve-seeds", "0", "--threads", "1"]
    p = ablation.build(ablation.parse_args(base + ["--target-resize", "nearest"]))
    stages = {s.name: s for s in p.stages}
    assert {n for n in stages if n.startswith("cache-")} == {
        "cache-annotated-zbuffer",
        "cache-annotated-nearest",
        "cache-raw-nearest",
        "cache-audited-nearest",
        "cache-val",
    }
    assert (
        stages["annotated+lr-seed0"].after[0] == "cache-annotated-nearest"
        and stages["annotated+lr-seed0"].params["target_resize"] == "nearest"
    )
    assert stages["raw+lr-seed1"].after[0] == "cache-raw-nearest"
    p = ablation.build(ablation.parse_args(base + ["--target-resize", "zbuffer"]))
    released = next(s for s in p.stages if s.name == "annotated+lr-released-seed0")
    assert released.after[0] == "cache-annotated-zbuffer" and released.params["target_resize"] == "zbuffer"

    p = ablation.build(ablation.parse_args(base + ["--study", "density", "--target-resize", "nearest"]))
    stages = {s.name: s for s in p.stages}
    assert stages["cache-filtered-nearest"].after == ("cache-annotated-zbuffer", "audit", "project-filtered")
    assert stages["project-filtered"].params["projection"]["method"] == "scan"
    assert ablation.training_stages(p) == ["curve-raw+lr-released-seed0", "curve-annotated+lr-released-seed0"] + [
        ablation.run_name(n, k)
        for k in (0, 1)
        for n in ("raw+lr (released)", "audited+lr (released)", "filtered+lr (released)", "annotated+lr (released)")
    ]
    assert {stages[f"{n}-seed0"].params["recipe"] for n in ("raw+lr-released", "filtered+lr-released")} == {"released"}
    assert set(stages["artifact-share"].params["caches"]) == {r.name for r in ablation.STUDIES["density"].rows}
    with pytest.raises(SystemExit):
        ablation.parse_args(base + ["--study", "density", "--curve-rows", "unsupervised"])


def test_raw_cache_holds_the_annotated_cache_frames(synth_drive, tmp_path):
    """The ablation's raw cache is built from the annotated cache's frames: only the targets differ."""
    import h5py

    from pipelines.steps import CacheInputs, build_cache, require_frames_of, write_cache_split

    cfg, _ = synth_drive
    raw, annotated = cfg.out / "raw", cfg.out / "data_depth_annotated"
    caches = {src: tmp_path / f"{src}.h5" for src in ("annotated", "raw")}
    inputs = CacheInputs(raw, annotated, 64, 128, jobs=1)
    build_cache(inputs, caches["annotated"], "annotated", [cfg.drive_name])
    split = tmp_path / "frames.txt"
    write_cache_split(caches["annotated"], split)
    assert split.read_text().splitlines() == [f"{cfg.date}/{cfg.drive_name} {k} l" for k in (5, 6)]
    build_cache(inputs, caches["raw"], "raw", [cfg.drive_name], split=split)
    frames = {}
    for src, path in caches.items():
        with h5py.File(path, "r") as f:
            frames[src] = (f["frame_id/drive"][:].tolist(), f["frame_id/frame"][:].tolist(), f.attrs["source"])
    assert frames["raw"][:2] == frames["annotated"][:2] == ([cfg.drive_name.encode()] * 2, [5, 6])
    assert (frames["annotated"][2], frames["raw"][2]) == ("annotated", "raw")
    require_frames_of(caches["raw"], caches["annotated"])  # the same frames: the rows pair by seed
    # Without a split, the raw source takes every frame of the drive: refused as another row's cache, and removed.
    build_cache(inputs, tmp_path / "all.h5", "raw", [cfg.drive_name])
    with h5py.File(tmp_path / "all.h5", "r") as f:
        assert f.attrs["n_samples"] == 12
    with pytest.raises(
        ValueError,
        match=rf"all\.h5: 12 samples, .*annotated\.h5 2; they differ from sample 0 \({cfg.date} {cfg.drive_name} 0 "
        rf"against {cfg.date} {cfg.drive_name} 5\): its rows would not pair",
    ):
        require_frames_of(tmp_path / "all.h5", caches["annotated"])
    assert not (tmp_path / "all.h5").exists()


def test_folder_inputs_count_by_their_newest_file(tmp_path):
    folder = tmp_path / "maps"
    (folder / "image_02").mkdir(parents=True)
    (folder / "image_02" / "0.png").write_text("x")
    calls = []
    p = Pipeline(
        tmp_path,
        [
            Stage(
                "a",
                lambda: calls.append("a") or (tmp_path / "a.txt").write_text("A"),
                (tmp_path / "a.txt",),
                inputs=(folder,),
            )
        ],
    )
    p.run(log=lambda s: None)
    p.run(log=lambda s: None)
    assert calls == ["a"]
    future = time.time() + 5
    os.utime(folder / "image_02" / "0.png", (future, future))  # the folder's own mtime does not change
    assert p.plan(p.stages[0]) == ("redo", f"input newer: {folder / 'image_02' / '0.png'}")
    p.run(log=lambda s: None, restart=True)
    assert calls == ["a", "a"]


def test_demo_chain_reruns_what_reads_a_touched_map(synth_drive, tmp_path):
    """The demo's stages each read the previous stage's files: after a full run nothing reruns;
    touching one projected map reruns audit, cache, train, evaluate (and the report), nothing upstream."""
    import dataclasses
    import json
    import shutil

    import h5py
    import numpy as np

    from pipelines.demo import build
    from pipelines.stages import Pipeline
    from pipelines.steps import DATE, SynthDrive, flags_folder, projected_folder
    from semidepth.train.config import DEMO
    from semidepth.train.loop import read_metrics

    world, _ = synth_drive
    drives = (SynthDrive("9001", world.frames, 0), SynthDrive("9002", world.frames, 1))

    def synth() -> None:
        """The suite's synthetic drive under both names (generating two drives here would take minutes)."""
        root = tmp_path / "synth"
        (root / "raw" / DATE).mkdir(parents=True, exist_ok=True)
        for calib in (world.out / "raw" / DATE).glob("calib_*.txt"):
            shutil.copy(calib, root / "raw" / DATE / calib.name)
        for d in drives:
            for sub in (Path("raw") / DATE, Path("data_depth_annotated") / "train", Path("truth")):
                shutil.copytree(world.out / sub / world.drive_name, root / sub / d.name, dirs_exist_ok=True)

    def run(restart: bool = False) -> list[str]:
        stages = build(
            tmp_path,
            DEMO.with_overrides(max_steps=2, batch_size=2),
            jobs=1,
            train_drives=drives[:1],
            test_drive=drives[1],
        ).stages
        ran: list[str] = []
        Pipeline(tmp_path, [dataclasses.replace(stages[0], run=synth), *stages[1:]]).run(
            log=lambda line: ran.append(line.split("]")[0][1:]) if "running" in line else None, restart=restart
        )
        return ran

    assert run() == ["synth", "project", "audit", "cache", "cache-val", "train", "evaluate", "baseline", "report"]
    with h5py.File(tmp_path / "cache" / "train.h5", "r") as f:
        assert f.attrs["source"] == "audited" and f.attrs["n_samples"] == 2
        assert f.attrs["target_resize"] == "nearest"  # the demo's recipe, released
        config = json.loads(f.attrs["config"])
        assert config["projected"] == str(tmp_path / "projected")
        assert config["flags"] == [str(flags_folder(tmp_path / "audit", drives[0].name).parents[2])]
        assert json.loads(f["provenance"][0])["targets"][0].startswith(f"{drives[0].name}/proj_depth/velodyne_raw/")
    plain, pp = (json.loads((tmp_path / name).read_text()) for name in ("metrics.json", "metrics_post_processed.json"))
    assert plain["images"] == pp["images"] == 2
    assert (plain["inference"]["post_process"], pp["inference"]["post_process"]) == (False, True)
    assert [r["step"] for r in read_metrics(tmp_path / "run" / "metrics.jsonl") if "val_abs_rel" in r] == [0, 2]
    blind = json.loads((tmp_path / "image_blind.json").read_text())
    assert blind["images"] == 2 and blind["inference"]["kind"] == "depth"
    assert np.load(tmp_path / "image_blind.npy").shape == (1, 375, 1242)  # the synthetic camera's full size
    net, baseline = plain["mean"]["sparse"]["abs_rel"], blind["mean"]["sparse"]["abs_rel"]
    assert 0 < baseline < 1 and net != baseline
    report = (tmp_path / "report.md").read_text()
    assert "![held-out frames](heldout.png)" in report and "![learning curves](learning.png)" in report
    assert "Recipe `released`" in report and "target" not in report.split("## Result")[1].split("##")[0]
    verdict = "is" if net < baseline else "did **not** beat"
    assert (
        f"Against the annotated maps of {drives[1].name} (Garg crop), the network's Abs Rel {net:.3f} {verdict}"
        in report
    )
    assert f"the image-blind baseline's {baseline:.3f}" in report
    assert f"with Monodepth's post-processing (`--post-process`): {pp['mean']['dense']['abs_rel']:.3f}" in report
    assert "| dense, post-processed |" in report and "| image-blind baseline, sparse (2 images) |" in report
    # the demo's LiDAR weight replaces the recipe's 15, in config.json and in the report
    assert json.loads((tmp_path / "run" / "config.json").read_text())["lidar_weight"] == DEMO["lidar_weight"] == 5.0
    assert "lidar_weight `5.0`" in report
    assert (tmp_path / "heldout.png").is_file() and (tmp_path / "learning.png").is_file()
    assert run() == []
    os.utime(projected_folder(tmp_path / "projected", drives[0].name) / "image_03" / "0000000005.png")
    with pytest.raises(StageRefused, match=r"stage 'audit': input newer: .*0000000005.png"):
        run()  # it would replace the audit (and the training after it): only when asked
    assert run(restart=True) == ["audit", "cache", "train", "evaluate", "baseline", "report"]
    assert run() == []


def test_kitti_pipeline_follows_the_chain(kitti_sample, tmp_path):

    from pipelines import kitti
    from pipelines.steps import flags_folder, projected_folder

    split = tmp_path / "train.txt"
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 5 l\n")
    args = kitti.parse_args(
        [
            "--raw",
            str(kitti_sample / "raw"),
            "--annotated",
            str(kitti_sample / "data_depth_annotated"),
            "--train-split",
            str(split),
            "--test-split",
            str(split),
            "--out",
            str(tmp_path / "run"),
            "--source",
            "audited",
            "--encoder",
            "resnet18",
            "--epochs",
            "1",
            "--workers",
            "0",
            "--jobs",
            "1",
        ]
    )
    stages = {s.name: s for s in kitti.build(args).stages}
    assert list(stages) == ["project", "audit", "cache", "train", "evaluate", "baseline", "report"]
    work, drive = (tmp_path / "run").resolve(), "2011_09_26_drive_0001_sync"
    assert (
        stages["audit"].after == ("project",) and projected_folder(work / "projected", drive) in stages["audit"].inputs
    )
    assert stages["cache"].after == ("audit",) and flags_folder(work / "audit", drive) in stages["cache"].inputs
    assert stages["train"].after == ("cache",) and stages["evaluate"].after == ("train",)
    assert (
        stages["baseline"].after == ("project",)
        and projected_folder(work / "projected", drive) in stages["baseline"].inputs
    )


def test_demo_training_schedule_defaults_to_the_trainers():
    from pipelines.demo import train_options
    from semidepth.train.config import DEMO, TrainConfig

    base = dict(out=Path("unused-run"), cache=Path("unused.h5"))
    options = train_options(DEMO, Path("val.h5"))
    assert "lr_milestones" not in options and "lr_gamma" not in options and "epochs" not in options
    assert options == DEMO.options() | {"val_cache": Path("val.h5"), "seed": 0, "threads": None}
    default = TrainConfig(**base, **options)
    assert (
        (default.lr_milestones, default.lr_gamma)
        == (TrainConfig(**base).lr_milestones, TrainConfig(**base).lr_gamma)
        == ((0.6, 0.8), 0.5)
    )
    assert (
        default.total_steps(30) == 600
    )  # max_steps alone: 600 steps on 30 batches an epoch, not 25 epochs' 750 cut to 600
    custom = TrainConfig(
        **base, **train_options(DEMO.with_overrides(lr_milestones=(0.5, 0.75), lr_gamma=0.25), Path("val.h5"))
    )
    assert (custom.lr_milestones, custom.lr_gamma) == ((0.5, 0.75), 0.25)


def test_kitti_steps_alone_bound_the_run(tmp_path):
    """``pipelines kitti --steps 100`` trains 100 steps on a cache of 1 batch an epoch (the paper's 25 epochs no cap)."""
    import argparse

    from pipelines import kitti
    from semidepth.train.config import TrainConfig

    given = dict(height=256, width=512, encoder=None, epochs=None, steps=100, batch_size=None, seed=None, workers=None)
    options = kitti.train_options(argparse.Namespace(**given))
    assert options == {"height": 256, "width": 512, "max_steps": 100}
    assert TrainConfig(out=tmp_path, **options).total_steps(1) == 100
    both = kitti.train_options(argparse.Namespace(**given | {"epochs": 2}))
    assert TrainConfig(out=tmp_path, **both).total_steps(1) == 2  # both given: whichever comes first
    with pytest.raises(ValueError, match="--encoder: expected one of"):
        kitti.train_options(argparse.Namespace(**given | {"encoder": "vgg"}))
    with pytest.raises(
        ValueError, match=r"--width: must be a multiple of 64, got 100$"
    ):  # the flag, not TrainConfig.width
        kitti.train_options(argparse.Namespace(**given | {"width": 100}))
