"""A run that cannot fit in memory is refused before any step; a long one that fits runs."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sim import memory_budget as memory
from sim import runner
from sim.errors import ScenarioError
from sim.loop import Simulation, row_widths, trajectory_bytes
from sim.model import build
from sim.scenario import parse
from tests.conftest import SCENARIOS

GiB = 1024**3


class Hold:
    """Gravity compensation whose recorded command is 2 wide (not nu = 3)."""

    command_size = 2

    def reset(self, model, data):
        pass

    def __call__(self, model, data):
        data.ctrl[:] = data.qfrc_bias
        return data.ctrl[:2]


class Tip:
    name, shape = "tip", (2, 3)

    def __call__(self, model, data, out):
        out[:] = 0.0


def _ex2(**update):
    data = yaml.safe_load((SCENARIOS / "ex2_planar3r.yaml").read_text())
    data.update(update)
    return data


def test_estimate_is_the_trajectory_that_run_allocates():
    robot = build("planar3r")
    sim = Simulation(robot.model)
    sim.reset([0.1, 0.2, 0.3])
    traj = sim.run(Hold(), 57, probes=[Tip()])
    widths = row_widths(robot.model, [Tip()], Hold())
    assert widths == {"t": 1, "q": 3, "qdot": 3, "ctrl": 3, "qacc": 3, "command": 2,
                      "signals.tip": 6}
    arrays = [traj.t, traj.q, traj.qdot, traj.ctrl, traj.qacc, traj.command,
              *traj.signals.values()]
    actual = sum(a.nbytes for a in arrays)
    # Every array counted with N + 1 rows: one spare row of those with N.
    assert trajectory_bytes(57, widths) == actual + 8 * (3 + 3 + 2 + 6)
    # A list of widths works the same; one more array is one more entry.
    assert trajectory_bytes(57, list(widths.values())) == trajectory_bytes(57, widths)
    assert trajectory_bytes(57, [*widths.values(), 3]) - trajectory_bytes(57, widths) == 8 * 58 * 3


def test_ten_minutes_at_10khz_fits_and_1e7_seconds_does_not():
    robot = build("planar3r", timestep=1e-4)
    widths = row_widths(robot.model)
    sc = parse(_ex2(duration=600.0), source="long.yaml")
    need = memory.check_fits(sc, sc.n_steps, widths, available=int(20.1 * GiB))
    assert sc.n_steps == 6_000_000 and need == 8 * 6_000_001 * 16  # 768 MB
    huge = parse(_ex2(duration=1e7), source="scenarios/ex2_planar3r.yaml")
    with pytest.raises(ScenarioError) as info:
        memory.check_fits(huge, huge.n_steps, widths, available=int(20.1 * GiB))
    assert str(info.value) == (
        "scenarios/ex2_planar3r.yaml: duration: expected a run that fits in memory: 1e+11 "
        "steps (duration 1e+07 s / timestep 0.0001 s) need 11.6 TiB, 20.1 GiB available")


def test_a_tiny_timestep_is_blamed_on_the_timestep():
    sc = parse(_ex2(timestep=1e-12), source="x.yaml")
    with pytest.raises(ScenarioError, match=r"^x\.yaml: timestep: expected a run that fits in "
                                            r"memory: 2\.5e\+12 steps .* need 291 TiB, "):
        runner.run(sc)


@pytest.mark.parametrize(("key", "value"), [("duration", 1e7), ("timestep", 1e-12)])
def test_cli_exits_2_with_one_line_naming_key_and_memory(tmp_path, cli, key, value):
    # In-process (sim.cli.main): the check is the status and the one line; the console
    # script's own process is test_exit_codes'.
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(_ex2(**{key: value})))
    r = cli("run", path, "--no-log")
    assert r.code == 2
    assert r.out == ""
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.err
    assert lines[0].startswith(f"testbed: {path}: {key}: expected a run that fits in memory: ")
    assert "iB available" in lines[0] and " need " in lines[0]


@pytest.mark.parametrize(("update", "key"), [
    ({"duration": 1e300}, "duration"),
    ({"timestep": 1e-320}, "timestep"),
])
def test_step_counts_beyond_floats_are_refused_by_the_schema(update, key):
    with pytest.raises(ScenarioError, match=rf"^x\.yaml: {key}: expected at most 9\.01e\+15 "
                                            r"timesteps"):
        parse(_ex2(**update), source="x.yaml")


def test_control_period_overflow_is_a_scenario_error():
    with pytest.raises(ScenarioError, match=r"^x\.yaml: control_period: expected a whole multiple"):
        parse(_ex2(control_period=1e300), source="x.yaml")


def test_available_bytes_reads_meminfo_then_falls_back_to_sysconf(tmp_path, monkeypatch):
    info = tmp_path / "meminfo"
    info.write_text("MemTotal:       24000000 kB\nMemFree:  1 kB\nMemAvailable:   21076377 kB\n")
    assert memory.available_bytes(info) == 21076377 * 1024
    pages = {"SC_PAGE_SIZE": 4096, "SC_AVPHYS_PAGES": 1000, "SC_PHYS_PAGES": 5000}
    monkeypatch.setattr(memory.os, "sysconf", lambda name: pages[name])
    assert memory.available_bytes(tmp_path / "none") == 4096 * 1000
    info.write_text("MemTotal: 1 kB\n")  # an old kernel: no MemAvailable line
    assert memory.available_bytes(info) == 4096 * 1000
    assert memory.format_bytes(20.1 * GiB) == "20.1 GiB"
    assert memory.format_bytes(745 * GiB) == "745 GiB"
    assert memory.format_bytes(512) == "512 B"


def test_a_long_run_that_fits_keeps_every_step_and_passes_its_motion_checks():
    """1e6 steps (100 s at 10 kHz) of the RPR of exercise 2: every row, checks at T."""
    data = yaml.safe_load((SCENARIOS / "ex2_rpr.yaml").read_text())
    data["duration"] = 100.0
    result = runner.run(parse(data, source="ex2_rpr_long.yaml"))
    tr = result.trajectory
    assert tr.n_steps == 1_000_000 and len(tr.q) == 1_000_001
    assert tr.t[-1] == pytest.approx(100.0, abs=1e-9)
    assert np.isfinite(tr.q).all()
    checks = {c.name: c for c in result.checks}
    assert checks["q_f"].passed and checks["qddot_0"].passed and checks["qdot_T"].passed
    assert checks["k"].passed
    # Free of gravity, the residual qdot(T) (about 1e-4) drifts q for 99 s: measured.
    assert 1e-3 < checks["rest_drift"].simulated < 0.1
