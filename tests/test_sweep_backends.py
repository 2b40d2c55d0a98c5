"""``testbed sweep`` on every exercise: the section's distributions, the exercise's
defaults, the backends (one process, a pool, Ray, a batched law) giving the same rows,
the results table, the map, Ctrl-C."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest
import yaml

from sim import distributions, draws, runner
from sim.errors import ScenarioError
from sim.exercises.ex2 import variants as ex2_variants
from sim.exercises.ex3 import variants as ex3_variants
from sim.scenario import load, parse
from sim.sweep import episodes, maps, results
from sim.sweep.run import sweep
from tests.conftest import EX1_SWEEP, SCENARIOS

EX1 = EX1_SWEEP  # exercise 1 [ii], 50 steps, the obstacle's centre drawn


def _ex1(**update):
    return parse({**EX1, **update}, source="ex1_sweep.yaml")


def _ex3(sweep_section=None, duration=0.2):
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    data.update(duration=duration)
    data["controller"]["T"] = duration
    if sweep_section is not None:
        data["sweep"] = sweep_section
    return parse(data, source="ex3_sweep.yaml")


def _rows(result):
    return results.columns(result.rows)


def test_one_and_two_workers_give_the_same_rows_bit_for_bit():
    sc = _ex1()
    one = sweep(sc, n=8, seed=4, workers=1, batch=False)
    two = sweep(sc, n=8, seed=4, workers=2, batch=False)
    assert (one.backend, two.backend) == ("serial", "pool")
    assert _rows(one) == _rows(two)
    # The values are the section's, drawn per episode from (seed, index).
    x = np.array(_rows(one)["obstacle.center.0"])
    assert ((x >= 0.5) & (x <= 0.66)).all() and len(set(x)) == 8
    again = sweep(sc, n=3, seed=4, workers=1, batch=False)  # episode i does not depend on n
    assert _rows(again)["obstacle.center.0"] == list(x[:3])
    other = sweep(sc, n=3, seed=5, workers=1, batch=False)
    assert _rows(other)["obstacle.center.0"] != list(x[:3])


def test_the_ray_backend_gives_the_local_rows():
    pytest.importorskip("ray")
    sc = _ex1()
    local = sweep(sc, n=6, seed=1, workers=1, batch=False)
    remote = sweep(sc, n=6, seed=1, backend="ray", workers=2, batch=False)
    assert remote.backend == "ray"
    assert _rows(remote) == _rows(local)


def test_ray_not_installed_exits_2(cli, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(EX1))
    res = cli("sweep", path, "--n", "2", "--backend", "ray")
    assert res.code == 2
    assert res.err.strip() == ("testbed: --backend: the ray backend needs Ray, which is not "
                               "installed; install the extra: pip install 'testbed[cluster]'")


@pytest.mark.parametrize(
    ("section", "message"),
    [({"params.B.1": {"uniform": [1.2, 0.8]}},
      "s.yaml: sweep: params.B.1: expected uniform: [lo, hi] with finite lo < hi, got [1.2, 0.8]"),
     ({"params.B.1": {"gaussian": {"mean": 1, "sd": 1}}},
      "s.yaml: sweep: params.B.1: unknown distribution 'gaussian'"),
     ({"params.m2": {"normal": {"mean": 8.0, "sd": 0}}},
      "s.yaml: sweep: params.m2: expected normal: {mean, sd} with finite numbers, sd > 0"),
     ({"params.m2": {"grid": {"from": 1, "to": 2, "n": 0}}},
      "s.yaml: sweep: params.m2: expected grid: {from, to, n}"),
     ({"params.m2": {"choice": []}}, "s.yaml: sweep: params.m2: expected choice: [values...]"),
     ({"m2": {"uniform": [1, 2]}}, "s.yaml: sweep: m2: expected a dotted scenario key"),
     ({"params.B.5": {"uniform": [1, 2]}},
      "s.yaml: sweep.params.B.5: expected a key of this scenario (item 5 of a vector of 2)"),
     ({"params.mass": {"uniform": [1, 2]}},
      "s.yaml: sweep.params.mass: expected a key of this scenario (no key 'mass' there)"),
     ({"params.B": {"uniform": [1, 2]}},
      "s.yaml: sweep.params.B: expected a key of one value (a number, or an item of a vector: "
      "params.B.0), got a vector"),
     ({"initial.q.0": {"uniform": [1, 2]}},
      "s.yaml: sweep.initial.q.0: expected a key of this scenario (no key 'q' there)")],
)
def test_a_bad_sweep_section_exits_2_naming_the_file_and_key(cli, tmp_path, section, message):
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    data["sweep"] = section
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    res = cli("sweep", path, "--n", "2")
    assert res.code == 2, res.err
    assert res.err.startswith(f"testbed: {tmp_path / message}"), res.err
    assert res.out == "" and len(res.err.splitlines()) == 1


def test_grids_make_a_product_and_infeasible_points_are_rows():
    sc = _ex3({"params.B.0": {"grid": {"from": 0.5, "to": 1.1, "n": 3}},
               "params.B.1": {"grid": {"from": 0.8, "to": 1.2, "n": 2}}}, duration=2.0)
    plan = distributions.plan(sc)
    assert plan.grid_size == 6 and plan.deterministic
    res = sweep(sc, seed=0, workers=2, batch=False)  # n: the grid's 6 points
    cols = _rows(res)
    assert list(zip(cols["params.B.0"], cols["params.B.1"], strict=True)) == [
        (0.5, 0.8), (0.8, 0.8), (1.1, 0.8), (0.5, 1.2), (0.8, 1.2), (1.1, 1.2)]
    # x_B = 1.1 is out of reach (L = 1): refused by the set-up, not drawn again.
    assert cols["status"] == ["passed", "passed", "infeasible"] * 2
    assert "no feasible draw in 1" in cols["reason"][2] and "params.B" in cols["reason"][2]
    assert res.count("infeasible") == 2 and res.redraws == 0 and res.passed


def test_infeasible_random_draws_are_drawn_again_and_counted():
    sc = _ex3({"params.B.0": {"uniform": [0.5, 1.4]}})  # |x_B| >= L = 1: out of reach
    res = sweep(sc, n=6, seed=2, workers=1, batch=False)
    x = np.array(_rows(res)["params.B.0"])
    assert (x < 1.0).all() and res.count("infeasible") == 0 and len(res.rows) == 6
    assert res.redraws > 0
    assert sum(r.redraws for r in res.rows) == res.redraws


def test_without_a_section_the_exercise_defaults_are_grades_variants():
    sc = _ex3()
    res = sweep(sc, n=2, seed=7, workers=1, batch=False)
    row = res.rows[1]
    # The default draw is testbed grade's: the same function, fed the episode's generator.
    data = episodes.make_spec(sc, distributions.plan(sc), seed=7, law=None).data
    want = draws.defaults(sc)(data, sc, np.random.default_rng([7, 1]))
    assert row.redraws == 0
    assert row.values["params.L"] == want["params"]["L"]
    assert row.values["params.B.1"] == want["params"]["B"][1]
    assert row.values["controller.T"] == want["controller"]["T"]
    assert draws.defaults(load(SCENARIOS / "ex2_rpr.yaml")) is ex2_variants.draw
    assert draws.defaults(sc) is ex3_variants.draw


def test_choice_and_normal_draw_their_values():
    sc = _ex3({"controller.timing": {"choice": ["path_cubic", "q2_cubic"]},
               "params.m2": {"normal": {"mean": 8.0, "sd": 0.5}}})
    res = sweep(sc, n=12, seed=0, workers=1, batch=False)
    cols = _rows(res)
    assert set(cols["controller.timing"]) == {"path_cubic", "q2_cubic"}
    m2 = np.array(cols["params.m2"])
    assert abs(m2.mean() - 8.0) < 0.5 and m2.std() > 0.1
    checks = {c[0] for c in res.rows[0].checks}
    assert "tau_0" in checks


def test_a_wrong_law_fails_in_the_rows(tmp_path):
    law = tmp_path / "zero.py"
    law.write_text("class Law:\n    def __init__(self, model, setup):\n        self.n = model.nu\n"
                   "    def reset(self, model, data):\n        pass\n"
                   "    def __call__(self, model, data):\n        return [0.0] * self.n\n")
    sc = _ex3({"params.B.0": {"uniform": [0.4, 0.6]}}, duration=2.0)
    good = sweep(sc, n=2, seed=0, workers=2, batch=False)
    bad = sweep(sc, n=2, seed=0, workers=2, batch=False, law=f"{law}:Law")
    assert good.passed and not bad.passed
    assert bad.count("failed") == 2 and bad.law.endswith("zero.py:Law")
    assert _rows(good)["params.B.0"] == _rows(bad)["params.B.0"]


def test_a_batched_law_plugs_in_through_sim_batched(monkeypatch):
    sc = _ex1()
    calls = []

    def trajectories(scenarios, law, nthread=0):
        calls.append(len(scenarios))
        return [runner.run(s, law=law).trajectory for s in scenarios]

    fake = types.ModuleType("sim.batched")
    fake.supports = lambda scenario, law: True
    fake.summarizes = lambda scenario, keys, *, defaults, law: False  # no summaries-only mode
    fake.trajectories = trajectories
    monkeypatch.setitem(sys.modules, "sim.batched", fake)
    import sim

    monkeypatch.setattr(sim, "batched", fake, raising=False)
    batched = sweep(sc, n=5, seed=3)
    assert batched.backend == "batched" and calls == [5]
    serial = sweep(sc, n=5, seed=3, batch=False, workers=1)
    assert _rows(batched) == _rows(serial)
    # The checks are run on what trajectories() returned: swapped runs, other rows.
    fake.trajectories = lambda scenarios, law, nthread=0: trajectories(scenarios, law)[::-1]
    swapped = sweep(sc, n=5, seed=3)
    a, b = _rows(swapped), _rows(serial)
    assert a["obstacle.center.0"] == b["obstacle.center.0"]
    moved = [k for k in a if k.startswith("metric.") and a[k] != b[k]]
    assert moved, "the metrics of swapped trajectories came out the same"


def test_cli_writes_the_table_and_the_map_and_json(cli, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(EX1))
    res = cli("sweep", path, "--n", "6", "--workers", "1", "--no-batch", "--json")
    assert res.err == ""  # no progress bar: not a terminal
    obj = json.loads(res.out)
    assert obj["episodes"] == 6 and obj["backend"] == "serial"
    assert obj["map_keys"] == ["obstacle.center.0", "obstacle.center.1"]
    assert obj["nominal"] == {"obstacle.center.0": 0.58, "obstacle.center.1": -0.21}
    table = tmp_path / "logs" / "s.sweep.parquet"
    assert obj["files"] == {"table": "logs/s.sweep.parquet", "map": "logs/s.sweep-map.png",
                            "page": "logs/s.sweep.html"}
    cols = results.read_table(table)
    assert cols["index"] == list(range(6))
    assert {"check.H_obs.error", "check.H_obs.passed", "obstacle.center.0"} <= set(cols)
    assert (tmp_path / "logs" / "s.sweep-map.png").read_bytes()[:4] == b"\x89PNG"
    assert "s.sweep-map.png" in (tmp_path / "logs" / "s.sweep.html").read_text()
    res = cli("sweep", path, "--n", "2", "--map", "obstacle.center.0,params.l1")
    assert res.code == 2 and "--map: expected two drawn keys with numbers" in res.err


def test_csv_without_pyarrow(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "have_pyarrow", lambda: False)
    res = sweep(_ex1(), n=2, seed=0, workers=1, batch=False)
    path = results.write_table(res.rows, results.table_path(tmp_path, "x"))
    assert path.name == "x.sweep.csv"
    cols = results.read_table(path)
    assert cols["index"] == ["0", "1"] and float(cols["obstacle.center.0"][1]) == pytest.approx(
        res.rows[1].values["obstacle.center.0"], abs=1e-12)


def test_ctrl_c_keeps_the_finished_rows(cli, tmp_path, monkeypatch):
    run_chunk = episodes.run_chunk
    done = []

    def interrupt_at_third(spec, indices):
        if len(done) == 2:
            raise KeyboardInterrupt
        done.append(indices)
        return run_chunk(spec, indices)

    from sim.sweep import backends

    monkeypatch.setattr(backends, "run_chunk", interrupt_at_third)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(EX1))
    res = cli("sweep", path, "--n", "5", "--workers", "1", "--no-batch")
    assert res.code == 130 and res.out == ""
    assert res.err.strip() == ("testbed: sweep interrupted after 2 of 5 episodes; their rows "
                               "are in logs/s.sweep.parquet")
    assert res.out == ""
    cols = results.read_table(tmp_path / "logs" / "s.sweep.parquet")
    assert cols["index"] == [0, 1]
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["s.sweep.parquet"]


def test_map_marks_the_scenarios_point_and_the_chosen_check(tmp_path):
    res = sweep(_ex1(), n=4, seed=0, workers=1, batch=False)
    keys = maps.map_keys(res, None)
    assert keys == ("obstacle.center.0", "obstacle.center.1")
    assert maps.nominal_value(res, "obstacle.center.1") == -0.21
    check = maps.chosen_check(res, "H_obs")
    assert check is not None and check.name == "H_obs"
    with pytest.raises(ScenarioError, match="--map-check: expected one of"):
        maps.chosen_check(res, "nope")
    png = maps.draw_map(res, keys, check, tmp_path / "m.png")
    assert png.stat().st_size > 10_000


def test_legacy_qdot_max_still_sweeps_exercise_2():
    sc = load(SCENARIOS / "ex2_planar3r.yaml")
    plan = distributions.plan(sc, {})
    assert plan.defaults is False and plan.keys == ()
    from sim.sweep.run import episodes_of

    plan = episodes_of(sc)
    assert plan.keys == tuple([f"initial.q.{i}" for i in range(3)]
                              + [f"initial.qdot.{i}" for i in range(3)])
    assert plan.random[3][1] == distributions.Uniform(-2.0, 2.0)


def test_the_progress_bar_counts_episodes_and_is_off_without_a_terminal(capsys):
    import io

    from sim.sweep import progress

    out = io.StringIO()
    bar = progress.Bar(4, enabled=True, stream=out)
    bar(1)
    bar(3)
    bar.close()
    text = out.getvalue()
    assert "4/4" in text and "episode/s" in text
    silent = progress.Bar(4, enabled=False)
    silent(4)
    silent.close()
    assert capsys.readouterr() == ("", "")
    assert progress.wanted(json_output=False) is False  # pytest's streams are not terminals


@pytest.mark.parametrize("path", sorted((SCENARIOS / "sweeps").glob("*.yaml")), ids=lambda p: p.stem)
def test_the_example_sweeps_load_and_their_keys_exist(path):
    from sim.sweep.run import episodes_of

    sc = load(path)
    plan = episodes_of(sc)
    assert len(plan.keys) == 2 and not plan.defaults
    runner.prepare(sc)  # the scenario's own point sets up (testbed run runs it)
    spec = episodes.make_spec(sc, plan, seed=0, law=None)
    data, values = episodes.draw(spec, 0, np.random.default_rng([0, 0]), sc)
    assert set(values) == set(plan.keys)


@pytest.mark.parametrize("make", [_ex1, _ex3], ids=["ex1", "ex3"])
def test_the_batched_laws_give_the_rows_of_the_one_at_a_time_loop(make):
    # sim.batched steps the episodes many at once with the exam's laws vectorized; the
    # rows (draws, each check's error and verdict, metrics) are the loop's to 1e-9.
    sc = make() if make is _ex1 else make({"params.B.0": {"uniform": [0.4, 0.6]}})
    batched = sweep(sc, n=4, seed=6)
    loop = sweep(sc, n=4, seed=6, batch=False, workers=1)
    assert (batched.backend, loop.backend) == ("batched", "serial")
    a, b = _rows(batched), _rows(loop)
    assert a.keys() == b.keys()
    for key in a:
        if all(isinstance(v, float) for v in a[key] + b[key]):
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-9, err_msg=key)
        else:
            assert a[key] == b[key], key
