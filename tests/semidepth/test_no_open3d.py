"""semidepth on a machine without open3d and pykitti (as the GPU machines are): it imports, trains, evaluates.

The child processes install a ``sys.meta_path`` finder that refuses those packages (and
their submodules) before anything else is imported, so a stray import anywhere in
semidepth, or in the light kittiprep modules it reads caches and images with, fails the
test with the importer's traceback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BLOCKED = ("open3d", "pykitti")

BLOCKER = textwrap.dedent(f"""
    import importlib.abc, sys

    class Refuse(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in {BLOCKED!r}:
                raise ImportError(f"{{name}} is blocked: semidepth must not need it")
            return None

    sys.meta_path.insert(0, Refuse())
""")


def run_blocked(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "blocked.py"
    script.write_text(BLOCKER + textwrap.dedent(code))
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600
    )


def test_the_blocker_blocks(tmp_path):
    done = run_blocked("import open3d\n", tmp_path)
    assert done.returncode != 0 and "open3d is blocked" in done.stderr


def test_every_semidepth_module_imports_without_open3d(tmp_path):
    done = run_blocked(
        """
        import importlib, pkgutil, sys
        import semidepth
        names = [m.name for m in pkgutil.walk_packages(semidepth.__path__, "semidepth.")]
        for name in names:
            importlib.import_module(name)
        assert not {"open3d", "pykitti"} & set(sys.modules)
        print(len(names), "modules")
    """,
        tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert int(done.stdout.split()[0]) > 30


def test_train_and_evaluate_from_a_cache_without_open3d(synth_drive, raw_cache, tmp_path):
    synth, _ = synth_drive
    cache = raw_cache
    run_dir = tmp_path / "run"
    done = run_blocked(
        f"""
        import sys
        from semidepth.cli import main
        common = ["--quiet"]
        assert main(["train", "--out", {str(run_dir)!r}, "--cache", {str(cache)!r}, "--max-steps", "2",
                     "--checkpoint-every", "1", "--encoder", "resnet18", "--batch-size", "2", "--height", "64",
                     "--width", "128", "--device", "cpu", "--workers", "1", *common]) == 0
        assert main(["evaluate", "--checkpoint", {str(run_dir / "depth_net.pt")!r}, "--cache", {str(cache)!r},
                     "--raw", {str(synth.out / "raw")!r}, "--annotated", {str(synth.out / "data_depth_annotated")!r},
                     "--out", {str(tmp_path / "metrics.json")!r}, *common]) == 0
        assert not {{"open3d", "pykitti"}} & set(sys.modules), sorted({{"open3d", "pykitti"}} & set(sys.modules))
    """,
        tmp_path,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (run_dir / "depth_net.pt").is_file() and (run_dir / "checkpoint.pt").is_file()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["images"] >= 1 and 0 < metrics["mean"]["sparse"]["abs_rel"] < 10
