"""``python -m pipelines``: help, a wrong name, and a pipeline's bad input as one line."""

import subprocess
import sys


def _run(*args):
    return subprocess.run([sys.executable, "-m", "pipelines", *args], capture_output=True, text=True, timeout=120)


def test_help_lists_the_pipelines_and_exits_0():
    out = _run("--help")
    assert out.returncode == 0 and out.stderr == ""
    for name in ("demo", "kitti", "ablation"):
        assert f"\n  {name}" in out.stdout


def test_unknown_pipeline_is_one_error_line():
    out = _run("demos")
    assert out.returncode == 2
    assert (
        out.stderr.splitlines()[-1]
        == "python -m pipelines: error: unknown pipeline 'demos' (choose from demo, kitti, ablation)"
    )


def test_bad_input_is_one_line_not_a_traceback(tmp_path):
    out = _run(
        "kitti",
        "--raw",
        str(tmp_path),
        "--annotated",
        str(tmp_path),
        "--train-split",
        str(tmp_path / "absent.txt"),
        "--test-split",
        str(tmp_path / "absent.txt"),
        "--out",
        str(tmp_path / "run"),
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        f"python -m pipelines kitti: error: {tmp_path / 'absent.txt'}: split file does not exist"
    ]
