"""``lfd learn`` / ``lfd demo`` settings of the BP-AR-HMM (--segmentation NAME=VALUE)."""
from __future__ import annotations

import argparse

import pytest

from lfd_data import DataError

from lfd_executive import learn_cli


def test_segmentation_settings_are_parsed_typed_and_checked():
    assert learn_cli.parse_settings(["prior_mean=identity", "k_precision=100"]) == {"prior_mean": "identity", "k_precision": 100.0}
    assert learn_cli.parse_settings(["prior_mean=identity k_precision=100"]) == {"prior_mean": "identity", "k_precision": 100.0}
    assert learn_cli.parse_settings([]) == {}
    with pytest.raises(DataError, match="not NAME=VALUE"):
        learn_cli.parse_settings(["k_precision"])
    with pytest.raises(DataError, match="unknown segmentation setting"):
        learn_cli.parse_settings(["chains=3"])          # the MCMC budget has its own options


def test_lfd_learn_refuses_a_bad_setting_before_reading_any_bag(tmp_path, capsys):
    p = argparse.ArgumentParser()
    learn_cli.add_arguments(p)
    args = p.parse_args([str(tmp_path / "no_such_bag"), "--out", str(tmp_path / "m"), "--segmentation", "sigma_scale=big"])
    assert learn_cli.run(args) == 1
    assert "sigma_scale='big' is not a float" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def test_lfd_learn_writes_a_model_and_reports_it_and_refuses_to_overwrite_it(tmp_path, capsys):
    """The README's first "Using it" command, on a tiny budget: the model directory's files, the
    printed summary (matching the model written), then a second run onto the same directory is
    refused without --overwrite before any bag is read."""
    import json
    import pathlib
    import re

    from lfd_executive.task_model import TaskModel

    bags = pathlib.Path(__file__).resolve().parents[2] / "bags" / "pick_and_place"
    out = tmp_path / "model"
    p = argparse.ArgumentParser()
    learn_cli.add_arguments(p)
    argv = [str(bags), "--out", str(out), "--chains", "1", "--iterations", "20", "--seed", "0", "--jobs", "1"]
    assert learn_cli.run(p.parse_args(argv)) == 0
    printed = capsys.readouterr()
    assert "learning from 5 demonstrations (pp_01, pp_02, pp_03, pp_04, pp_05); 1 chains x 20 iterations, seed 0" in printed.err

    for name in ("model.json", "segmentation.json", "frames.json", "dmps.json", "fsa.json", "fsa_basic.json",
                 "segmentation.png", "fsa.png", "fsa_basic.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert sorted(x.name for x in (out / "demonstrations").iterdir()) == [f"pp_0{i}" for i in range(1, 6)]
    meta = json.loads((out / "model.json").read_text())
    assert meta["seed"] == 0 and meta["config"]["chains"] == 1 and meta["config"]["iterations"] == 20

    model = TaskModel.load(out)
    seg = model.segmentation
    lines = printed.out.splitlines()
    assert len(lines) == 3, printed.out
    assert lines[0] == (f"motion categories: {seg.num_motion_categories}; log likelihood {seg.log_likelihood:.1f} "
                        f"(chain 0, seed 0)")
    assert re.fullmatch(r"FSA: \d+ nodes before splitting, \d+ after \(\d+ semantic splits\)", lines[1]), lines[1]
    assert lines[1] == (f"FSA: {len(model.fsa_basic.nodes)} nodes before splitting, {len(model.fsa_split.nodes)} after "
                        f"({len(model.fsa_split.splits)} semantic splits)")
    assert lines[2] == f"model: {out}"
    assert seg.num_motion_categories >= 2 and len(model.dmps) >= len(model.demonstrations)

    before = {f: f.read_bytes() for f in out.rglob("*") if f.is_file()}
    assert learn_cli.run(p.parse_args(argv)) == 1
    again = capsys.readouterr()
    assert "already holds a model" in again.err and "--overwrite" in again.err, again.err
    assert "learning from" not in again.err and again.out == ""       # refused before any work
    assert {f: f.read_bytes() for f in out.rglob("*") if f.is_file()} == before
