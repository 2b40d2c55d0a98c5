"""examples/train_sb3.py with stable-baselines3 (the optional extra; `make test-rl`)."""

from __future__ import annotations

import importlib.util
import sys
import warnings

import numpy as np
import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.rl


def _example():
    spec = importlib.util.spec_from_file_location("train_sb3", ROOT / "examples" / "train_sb3.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["train_sb3"] = module
    spec.loader.exec_module(module)
    return module


def test_sb3_check_env_passes_without_a_warning():
    from stable_baselines3.common.env_checker import check_env

    ex = _example()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(ex.make_env().unwrapped)
        check_env(ex.make_env())


def test_ppo_trains_2000_steps_and_is_evaluated_beside_the_law(tmp_path):
    ex = _example()
    model = ex.train(2000, seed=0)
    assert model.num_timesteps >= 2000
    law = ex.evaluate(ex.exam_law_policy(), range(1000, 1003))
    ppo = ex.evaluate(lambda obs, raw: model.predict(obs, deterministic=True)[0], range(1000, 1003))
    assert law["success"] == 1.0  # the exam's law brings these starts to rest
    assert np.isfinite(law["peak"]).all() and law["final"].max() < ex.REST_TOL
    ex.figure(law, ppo, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 0
