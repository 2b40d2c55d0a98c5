"""A run's results on disk: ``<name>.json``, ``.npz`` and ``.rrd``, written and read back.

``testbed check`` and ``testbed run`` save each run's results in ``logs/`` (the object of
``testbed run --json`` with the scenario it ran, the recorded arrays, the rerun
recording); the report reads them back as ``Run`` records, re-running a scenario whose
results are missing or older than its file. Every file is written whole or not at all
(sim.atomic_files).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim import atomic_files, runner
from sim.errors import SimulationError, TestbedError
from sim.loop import Trajectory
from sim.recording import record
from sim.scenario import Scenario, load, parse

LOGS_DIR = Path("logs")


def result_files(logs_dir: str | Path, name: str) -> dict[str, Path]:
    """The files of scenario ``name`` in ``logs_dir``: rrd, json and npz."""
    d = Path(logs_dir)
    return {"rrd": d / f"{name}.rrd", "json": d / f"{name}.json", "npz": d / f"{name}.npz"}


def save_trajectory(traj: Trajectory, path: str | Path) -> None:
    """The recorded arrays of a run as one ``.npz`` (signals under ``signal:<name>``)."""
    arrays = {"timestep": np.asarray(traj.timestep), "t": traj.t, "q": traj.q,
              "qdot": traj.qdot, "ctrl": traj.ctrl, "qacc": traj.qacc, "command": traj.command}
    arrays.update({f"signal:{k}": v for k, v in traj.signals.items()})
    with atomic_files.replacing(path, suffix=".npz") as tmp:  # savez adds .npz to others
        np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]


def load_trajectory(path: str | Path) -> Trajectory:
    """A Trajectory read back from ``save_trajectory``'s file."""
    with np.load(path) as z:
        return Trajectory(
            timestep=float(z["timestep"]), t=z["t"], q=z["q"], qdot=z["qdot"],
            ctrl=z["ctrl"], qacc=z["qacc"],
            signals={k.removeprefix("signal:"): z[k] for k in z.files if k.startswith("signal:")},
            command=z["command"] if "command" in z.files else z["ctrl"])


def result_object(result: Any) -> dict[str, Any]:
    """What ``<name>.json`` holds: the object of ``run --json`` and the scenario it ran.

    ``scenario_file`` is the file it was read from; ``scenario_data`` its validated data
    (overrides applied), from which the report rebuilds the robot for the figures.
    """
    s = result.scenario
    return {**result.as_dict(), "scenario_file": s.source,
            "scenario_data": s.model_dump(mode="json", exclude={"source"})}


def save_run(result: Any, logs_dir: str | Path = LOGS_DIR, *, recording: bool = True,
             name: str | None = None) -> dict[str, Path]:
    """Write a run's results: ``<name>.json`` (result_object), ``.npz`` and ``.rrd``.

    ``name`` defaults to the result's (``run --log PATH`` writes them beside PATH).
    """
    files = result_files(logs_dir, name or result.name)
    files["json"].parent.mkdir(parents=True, exist_ok=True)
    atomic_files.write_text(files["json"], json.dumps(result_object(result), indent=1) + "\n")
    save_trajectory(result.trajectory, files["npz"])
    if recording:
        record(result, files["rrd"])
    else:
        files.pop("rrd")
    return files


@dataclass
class Run:
    """What the report shows of one scenario.

    Attributes:
        path: the scenario file.
        scenario: the validated scenario (None when the file is invalid).
        summary: the JSON object of the run (None when it could not run).
        trajectory: the recorded arrays (None when it could not run).
        error: the testbed's message when the scenario could not be run.
        rerun: True when the report ran it (no fresh results were found).
        figures: (caption, PNG) of its figures.
        result_name: the name of its results when read from the logs folder (a ``--law``
            run's ``<scenario>--<law>``); "": the scenario's name.
    """

    path: Path
    scenario: Scenario | None
    summary: dict[str, Any] | None = None
    trajectory: Trajectory | None = None
    error: str = ""
    rerun: bool = False
    figures: list[tuple[str, Path]] = field(default_factory=list)
    result_name: str = ""

    @property
    def name(self) -> str:
        """The results' name: ``<scenario>`` or, for a ``--law`` run, ``<scenario>--<law>``.

        The scenario's name for a scenario file (the file's stem when it is invalid).
        """
        if self.result_name:
            return self.result_name
        return self.scenario.name if self.scenario is not None else self.path.stem

    @property
    def law(self) -> str:
        """The law that ran (file:Class or module:Class), "" if unknown."""
        return str((self.summary or {}).get("law") or "")

    @property
    def passed(self) -> bool:
        """The run went to its end and passed every check."""
        return bool(self.summary and self.summary.get("passed"))

    @property
    def as_expected(self) -> bool:
        """The outcome is the scenario's ``expect``."""
        return self.summary is not None and expectation(self.summary)[1] \
            and not self.summary.get("failure")


def expectation(summary: dict[str, Any]) -> tuple[str, bool]:
    """(what the scenario expects, whether the saved run met it) from its JSON object."""
    expect = summary.get("expect", "pass")
    label = "pass" if expect == "pass" else "fail: " + ", ".join(expect.get("fail", []))
    if "as_expected" in summary:
        return label, bool(summary["as_expected"])
    failed = {c["name"] for c in summary.get("checks", []) if not c["passed"]}
    return label, failed == set(expect.get("fail", [])) if expect != "pass" else not failed


def _fresh(files: dict[str, Path], source: Path) -> bool:
    try:
        newest_input = source.stat().st_mtime
        return all(files[k].stat().st_mtime >= newest_input for k in ("json", "npz"))
    except OSError:
        return False


def load_run(path: str | Path, logs_dir: str | Path = LOGS_DIR) -> Run:
    """The results of scenario file ``path``: read from ``logs_dir``, or run (and saved)."""
    path = Path(path)
    try:
        scenario = load(path)
    except TestbedError as exc:
        return Run(path=path, scenario=None, error=str(exc))
    files = result_files(logs_dir, scenario.name)
    if _fresh(files, path):
        try:
            summary = json.loads(files["json"].read_text(encoding="utf-8"))
            return Run(path=path, scenario=scenario, summary=summary,
                       trajectory=load_trajectory(files["npz"]))
        except (OSError, ValueError, KeyError):
            pass  # unreadable: run it again
    try:
        result = runner.run(scenario)
    except SimulationError as exc:
        if exc.result is None:
            return Run(path=path, scenario=scenario, error=str(exc), rerun=True)
        result = exc.result  # diverged: what was run is saved and shown as failed
    except TestbedError as exc:
        return Run(path=path, scenario=scenario, error=str(exc), rerun=True)
    if result.interrupted:
        raise KeyboardInterrupt  # a partial run is no result to save or report
    save_run(result, logs_dir)
    return Run(path=path, scenario=scenario, summary=result.as_dict(),
               trajectory=result.trajectory, rerun=True)


def _scenario_of(summary: dict[str, Any]) -> Scenario | None:
    """The scenario a saved result ran (its data, else its file), or None."""
    source = str(summary.get("scenario_file") or f"{summary.get('scenario', 'result')}.yaml")
    data = summary.get("scenario_data")
    try:
        if isinstance(data, dict):
            return parse(data, source=source)
        return load(source)
    except TestbedError:
        return None


def load_results(logs_dir: str | Path, *, scenarios: set[str] | None = None) -> list[Run]:
    """The runs saved in ``logs_dir`` (every ``<name>.json`` with its ``.npz``), by name.

    Args:
        logs_dir: the results folder.
        scenarios: only the results of these scenario names (None: all).
    """
    runs = []
    for js in sorted(Path(logs_dir).glob("*.json")):
        npz = js.with_suffix(".npz")
        if js.name.startswith(".") or not npz.is_file():
            continue
        try:
            summary = json.loads(js.read_text(encoding="utf-8"))
            if not isinstance(summary, dict) or "checks" not in summary:
                continue
            if scenarios is not None and summary.get("scenario") not in scenarios:
                continue
            trajectory = load_trajectory(npz)
        except (OSError, ValueError, KeyError):
            continue  # not a result of the testbed (or unreadable): not reported
        scenario = _scenario_of(summary)
        path = Path(str(summary.get("scenario_file") or js.with_suffix(".yaml").name))
        runs.append(Run(path=path, scenario=scenario, summary=summary, trajectory=trajectory,
                        result_name=str(summary.get("name") or js.stem)))
    return runs
