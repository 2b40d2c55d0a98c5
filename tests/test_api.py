"""The Python API (from sim import run, load, Result) and imports without side effects."""

from __future__ import annotations

import os
import subprocess
import sys
import types

import numpy as np
import pytest

import sim
from sim.errors import ScenarioError
from tests.conftest import ROOT, SCENARIOS


def _python(code: str, **env: str) -> str:
    """Run ``code`` in a fresh interpreter without MUJOCO_GL or DISPLAY; its stdout."""
    clean = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**clean, **env})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_importing_sim_or_its_closed_forms_has_no_side_effect():
    out = _python("import os, sys, sim, sim.analytic, sim.analytic.rpr; "
                  "print(sorted(m for m in ('mujoco', 'mujoco.viewer', 'gymnasium') "
                  "if m in sys.modules), os.environ.get('MUJOCO_GL'))")
    assert out == "[] None"


def test_environments_register_when_gymnasium_comes_first_or_by_module_name():
    out = _python("import gymnasium as gym, sim; "
                  "env = gym.make('testbed/StopToRest-v0'); print(env.spec.id)")
    assert out == "testbed/StopToRest-v0"
    out = _python("import gymnasium as gym; "
                  "env = gym.make('sim.envs:testbed/PRSegment-v0'); print(env.spec.id)")
    assert out == "testbed/PRSegment-v0"


def test_offscreen_rendering_picks_egl_only_when_it_renders_and_the_user_chose_none():
    out = _python("import os, gymnasium as gym, sim.envs; "
                  "env = gym.make('testbed/StopToRest-v0', render_mode='rgb_array'); "
                  "env.reset(seed=0); before = os.environ.get('MUJOCO_GL'); "
                  "img = env.render(); print(before, os.environ['MUJOCO_GL'], img.shape)")
    assert out == "None egl (360, 480, 3)"


def test_run_load_and_result_are_the_package_api():
    assert sim.run is sim.runner.run and sim.Result is sim.runner.Result
    assert sim.load(SCENARIOS / "ex2_rpr.yaml").name == "ex2_rpr"
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        sim.nothing  # noqa: B018


def test_run_with_overrides_validates_them_as_a_file():
    base = sim.run(SCENARIOS / "ex1_i.yaml")
    longer = sim.run(SCENARIOS / "ex1_i.yaml", overrides={"params.l1": 0.55})
    assert longer.passed and longer.scenario.robot_params.l1 == 0.55
    assert not np.allclose(longer.check("M").simulated, base.check("M").simulated)
    with pytest.raises(ScenarioError) as info:
        sim.run(SCENARIOS / "ex1_i.yaml", overrides={"params.l1": -1.0, "controler.kp": 1})
    text = str(info.value)
    assert text.startswith(str(SCENARIOS / "ex1_i.yaml")) and "params.l1" in text
    assert "controler: unknown key" in text


def test_scenario_copies_are_validated():
    sc = sim.load(SCENARIOS / "ex2_rpr.yaml")
    assert sc.model_copy(update={"duration": 2.0}).duration == 2.0
    with pytest.raises(ScenarioError, match="duration"):
        sc.model_copy(update={"duration": -1.0})
    with pytest.raises(ScenarioError, match="params.nope: unknown key"):
        sc.model_copy(update={"params": {"nope": 1.0}})


def test_result_table_is_the_clis(cli):
    r = sim.run(SCENARIOS / "ex2_rpr.yaml")
    res = cli("run", SCENARIOS / "ex2_rpr.yaml", "--no-log")
    assert res.out.strip() == r.table().strip()
    assert r.check("qdot_T").passed
    with pytest.raises(KeyError, match="no check 'nope'; checks: q_f, qddot_0"):
        r.check("nope")


def test_to_dataframe_hands_pandas_one_column_per_entry(monkeypatch):
    # pandas is optional: a stand-in records what the testbed hands it.
    fake = types.ModuleType("pandas")
    fake.DataFrame = lambda cols: cols
    monkeypatch.setitem(sys.modules, "pandas", fake)
    r = sim.run(SCENARIOS / "ex1_avoid_ii.yaml", overrides={"duration": 0.05})
    cols = r.to_dataframe()
    n = r.trajectory.n_steps
    assert all(len(v) == n for v in cols.values())
    np.testing.assert_array_equal(cols["command[1]"], r.trajectory.command[:, 1])
    np.testing.assert_array_equal(cols["q[2]"], r.trajectory.q[:n, 2])
    assert {"t", "ctrl[0]", "qacc[2]", "H_obs[0]", "grad_H_obs[2]"} <= set(cols)
