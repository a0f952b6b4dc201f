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
