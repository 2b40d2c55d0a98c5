"""The benchmark's figures: names, floors and targets as the JSON gives them (not their speed)."""

from __future__ import annotations

import json

from sim.bench import envs, suite, timing


def test_a_figure_carries_its_floor_and_target_into_the_json():
    f = timing.Figure("vector_env_over_floor_X", 0.8, 0.9, "x", better="higher", floor=1.0)
    d = json.loads(json.dumps(f.as_dict()))
    assert (d["name"], d["value"], d["floor"], d["target"], d["better"]) == \
        ("vector_env_over_floor_X", 0.8, 1.0, 0.9, "higher")
    assert d["met"] is False
    assert timing.Figure("r", 2.9, 3.0, "x", floor=1.0).met
    assert not timing.Figure("r", 3.1, 3.0, "x", floor=1.0).met


def test_each_vector_env_gets_its_speedup_and_its_fraction_of_the_floor():
    figs = envs.vector_rate("testbed/StopToRest-v0", num_envs=2, n_steps=3, rounds=1)
    by_name = {f.name: f for f in figs}
    assert set(by_name) == {"vector_env_speedup_StopToRest-v0",
                            "vector_env_over_floor_StopToRest-v0"}
    over = by_name["vector_env_over_floor_StopToRest-v0"]
    assert (over.floor, over.target, over.better) == (1.0, 0.9, "higher")
    assert over.value > 0 and "steps/s" in over.detail
    speedup = by_name["vector_env_speedup_StopToRest-v0"]
    assert speedup.floor is not None and speedup.floor > 0 and speedup.target == 5.0


def test_the_table_shows_the_floor_and_the_load():
    out = {"machine": {**timing.machine(), "loadavg_end": "1.00 1.00 1.00"},
           "figures": [timing.Figure("closed_loop_ratio_ex1", 3.5, 3.0, "x", floor=1.0).as_dict()]}
    lines = suite.format_figures(out).splitlines()
    assert lines[0].split()[:5] == ["figure", "value", "floor", "target", "met"]
    assert lines[1].split()[:6] == ["closed_loop_ratio_ex1", "3.5", "x", "1", "<=", "3"]
    assert "NO" in lines[1]
    assert "load average" in lines[-1] and out["machine"]["date"] in lines[-1]
