"""``kittiprep audit-occlusions --projected`` reads ``project --filter-occlusions``' maps.

``project --filter-occlusions`` writes only ``proj_depth/velodyne_filtered``: the audit finds
them there (or is told ``--projected-kind filtered``), adopts the filter their ``meta.json``
records and says which maps it read; the filtered maps hold fewer points than the raw ones
and fewer of them disagree with the annotated maps.
"""

from __future__ import annotations

import json

from kittiprep.cli import main as kittiprep_main
from kittiprep.io.layout import audit_report


def _audit(drive, ann, projected, out, *more) -> int:
    return kittiprep_main(
        [
            "audit-occlusions",
            "--drive",
            str(drive),
            "--annotated",
            str(ann),
            "--projected",
            str(projected),
            "--out",
            str(out),
            "--figures",
            "0",
            "--jobs",
            "1",
            "--quiet",
            *more,
        ]
    )


def test_the_audit_reads_the_filtered_maps(synth_drive, tmp_path, capsys):
    cfg, _ = synth_drive
    drive, ann = cfg.out / "raw" / cfg.date / cfg.drive_name, cfg.out / "data_depth_annotated"
    for name, flag in (("raw", ()), ("filtered", ("--filter-occlusions",))):
        assert (
            kittiprep_main(
                ["project", "--drive", str(drive), "--out", str(tmp_path / name), "--jobs", "1", "--quiet", *flag]
            )
            == 0
        )
    capsys.readouterr()
    assert _audit(drive, ann, tmp_path / "filtered", tmp_path / "audit_filtered") == 0  # found without being told
    out = capsys.readouterr().out
    folder = tmp_path / "filtered" / cfg.drive_name / "proj_depth" / "velodyne_filtered"
    assert f"audited the maps of {folder} (occlusion filter scan)" in out
    assert _audit(drive, ann, tmp_path / "raw", tmp_path / "audit_raw", "--projected-kind", "raw") == 0
    filtered, raw = (
        json.loads(audit_report(tmp_path / f"audit_{k}", cfg.drive_name).read_text()) for k in ("filtered", "raw")
    )
    meta = json.loads((folder / "meta.json").read_text())
    assert (
        filtered["config"]["projection"]["occlusion_filter"] == meta["occlusion_filter"]
        and meta["occlusion_filter"]["method"] == "scan"
    )
    assert raw["config"]["projection"]["occlusion_filter"] is None
    by_key = {(e["frame"], e["cam"]): e for e in raw["entries"]}
    assert len(filtered["entries"]) == len(raw["entries"]) == 4  # frames 5 and 6, both cameras
    for e in filtered["entries"]:
        r = by_key[e["frame"], e["cam"]]
        assert 0 < e["n_points"] < r["n_points"]  # the filter drops points
        assert e["n_farther"] < r["n_farther"]  # and with them occlusion artifacts the annotated maps reveal


def test_a_kind_the_drive_lacks_is_one_line(synth_drive, tmp_path, capsys):
    cfg, _ = synth_drive
    drive, ann = cfg.out / "raw" / cfg.date / cfg.drive_name, cfg.out / "data_depth_annotated"
    assert (
        kittiprep_main(
            [
                "project",
                "--drive",
                str(drive),
                "--out",
                str(tmp_path / "p"),
                "--jobs",
                "1",
                "--quiet",
                "--filter-occlusions",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert _audit(drive, ann, tmp_path / "p", tmp_path / "a", "--projected-kind", "raw") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and f"{tmp_path / 'p' / cfg.drive_name / 'proj_depth' / 'velodyne_raw'}" in err[0]
        and "missing" in err[0]
    ), err
    assert not (tmp_path / "a").exists()
    assert (
        kittiprep_main(
            [
                "audit-occlusions",
                "--drive",
                str(drive),
                "--annotated",
                str(ann),
                "--out",
                str(tmp_path / "b"),
                "--projected-kind",
                "filtered",
            ]
        )
        == 2
    )
    assert "--projected-kind: give --projected ROOT too" in capsys.readouterr().err
