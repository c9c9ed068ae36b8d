"""Each option of a pipeline is one field of its config, and each field one flag."""

from __future__ import annotations

import dataclasses
import importlib

import pytest

from kitbase.options import flag_name, flags

PIPELINES = {"demo": "DemoConfig", "kitti": "KittiConfig", "ablation": "AblationConfig"}


@pytest.mark.parametrize("name", sorted(PIPELINES))
def test_each_field_is_one_flag_and_each_flag_one_field(name):
    module = importlib.import_module(f"pipelines.{name}")
    cls = getattr(module, PIPELINES[name])
    assert [f.name for f in dataclasses.fields(cls)] == list(flags(cls)), "a field without a flag"
    offered = [s for a in module.parser()._actions for s in a.option_strings if s not in ("-h", "--help")]
    assert sorted(offered) == sorted(flag_name(cls, n) for n in flags(cls))
    assert len(offered) == len(set(offered)) == len({a.dest for a in module.parser()._actions} - {"help"})
