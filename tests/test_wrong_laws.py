"""Laws the testbed did not write, judged by its checks (issue: any controller).

Every law of tests/laws/ goes through the contract (sim.law), on the exam's scenario and
on seeded variants with other data. A wrong law must fail the check that names what is
wrong; a correct one, computed another way than controllers/, must pass every check, as
the exam's own law does on the same data.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import yaml

from sim import runner
from sim.errors import ScenarioError
from sim.scenario import parse
from tests.conftest import ROOT, SCENARIOS, in_process

LAWS = ROOT / "tests" / "laws"
N_VARIANTS = 2


def base(name: str) -> dict:
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


def _merge(data: dict, over: dict) -> dict:
    out = copy.deepcopy(data)
    for k, v in over.items():
        out[k] = {**out[k], **v} if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    out.pop("expect", None)
    return out


def _feasible(data: dict, source: str) -> bool:
    try:
        runner.prepare(parse(data, source=source))
    except ScenarioError:
        return False
    return True


def _ex1_draw(rng: np.random.Generator, data: dict) -> dict:
    l1, l2, l3 = rng.uniform(0.35, 0.55), rng.uniform(0.6, 0.8), rng.uniform(0.3, 0.4)
    params = {"l1": l1, "l2": l2, "l3": l3, "m1": rng.uniform(7, 13), "m2": rng.uniform(7, 13),
              "m3": rng.uniform(3, 5), "mp": rng.uniform(1, 3)}
    q = [rng.uniform(0.4, 1.1), rng.uniform(0.15, 0.5) * l2, rng.uniform(-1.1, -0.4)]
    ang = rng.uniform(0, 2 * math.pi)
    over: dict = {"params": params, "initial": {"q": q},
                  "task": {"pdot_d": [math.cos(ang), math.sin(ang)]}}
    if "obstacle" in data:
        # Beside link 2's lower end, as in the exam (P_obs = a + (0.1, -0.1)).
        a = (l1 * math.cos(q[0]) - (q[1] - l2) * math.sin(q[0]),
             l1 * math.sin(q[0]) + (q[1] - l2) * math.cos(q[0]))
        over["obstacle"] = {"center": [a[0] + 0.1, a[1] - 0.1], "radius": 0.05}
    return over


def _ex2_draw(rng: np.random.Generator, data: dict) -> dict:
    n = 3
    over: dict = {"initial": {"q": rng.uniform(-0.6, 0.6, n).tolist(),
                              "qdot": (rng.choice([-1, 1], n) * rng.uniform(0.5, 1.5, n)).tolist()}}
    if data["model"] == "planar3r":
        over["params"] = {"l": rng.uniform(0.3, 0.6, n).tolist(), "m": rng.uniform(1, 5, n).tolist()}
        over["controller"] = {"T": float(np.round(rng.uniform(1.3, 2.0), 3))}
    else:  # the RPR: q2 stays inside [0, l2]
        over["initial"]["q"][1] = 0.3
        over["initial"]["qdot"][1] = float(rng.uniform(0.05, 0.2))
        over["controller"] = {"A_max": rng.uniform(1, 3, n).tolist()}
    return over


def _ex3_draw(rng: np.random.Generator, data: dict) -> dict:
    L = rng.uniform(0.9, 1.3)
    xa, xb = rng.uniform(0.2, 0.8) * L, rng.uniform(0.2, 0.8) * L
    ya = rng.uniform(1.5, 2.5)
    yb = ya - rng.choice([-1, 1]) * rng.uniform(0.5, 1.2)
    T = float(np.round(rng.uniform(1.5, 3.0), 1))
    return {"params": {"L": L, "d2": rng.uniform(0.4, 0.7) * L, "m1": rng.uniform(10, 20),
                       "m2": rng.uniform(5, 10), "I2": rng.uniform(0.8, 1.6),
                       "A": [xa, ya], "B": [xb, yb]},
            "controller": {"T": T}, "duration": T}


DRAWS = {"ex1": _ex1_draw, "ex2": _ex2_draw, "ex3": _ex3_draw}


def variants(name: str, seed: int) -> list[dict]:
    """The exam's scenario ``name`` and N_VARIANTS feasible seeded variants of it."""
    data = base(name)
    data.pop("expect", None)
    if data["controller"].get("formulas") == "printed":
        data["controller"]["formulas"] = "corrected"
    out = [data]
    rng = np.random.default_rng(seed)
    draw = DRAWS[name[:3]]
    while len(out) < 1 + N_VARIANTS:
        d = _merge(data, draw(rng, data))
        d["name"] = f"{name}_variant{len(out)}"
        if _feasible(d, f"{d['name']}.yaml"):
            out.append(d)
    return out


def run(data: dict, law: str | None, **over):
    data = _merge(data, over) if over else data
    return runner.run(parse(data, source=f"{data.get('name', 'variant')}.yaml"), law=law)


def spec(module: str, cls: str) -> str:
    return f"{LAWS / module}.py:{cls}"


def exam_run(name: str, law: str | None) -> runner.Result:
    """The law's in-process run of the exam's scenario ``name``, as its file holds it.

    conftest.in_process: one run per law in a worker, test_grading's reference for the law
    graded apart and the batched judge's tests' variant 0. ``law`` None: the exam's own
    law, the verdicts a user's law is compared with (here and through the CLI below).
    """
    r = in_process(SCENARIOS / f"{name}.yaml", law, 0)[0]
    assert isinstance(r, runner.Result), r
    return r


# (module, class, scenario family, the check that must fail on every data set)
WRONG = [
    ("ex1", "PlainPseudoinverse", "ex1_i", "kinetic_energy_excess"),
    ("ex1", "NoNullSpace", "ex1_ii", "qdot_r_ii"),
    ("ex1", "NoNullSpace", "ex1_avoid_ii", "min_clearance"),
    ("ex1", "HalfGradient", "ex1_ii", "qdot_r_ii"),
    ("ex1", "Zero", "ex1_i", "task_velocity"),
    ("ex2", "PrintedU", "ex2_planar3r", "qdot_T"),
    ("ex2", "PrintedK", "ex2_rpr_scaled", "peak_accel_ratio"),
    ("ex2", "NoGravity", "ex2_planar3r", "coordinated"),
    ("ex2", "Zero", "ex2_planar3r", "qdot_T"),
    ("ex2", "Zero", "ex2_rpr", "qdot_T"),
    ("ex2", "Stretched", "ex2_planar3r", "qdot_T"),
    ("ex2", "LastJointFaster", "ex2_rpr_scaled", "coordinated"),
    ("ex3", "PrintedF", "ex3", "lambda_max"),
    ("ex3", "PrintedVdot", "ex3", "p_T"),
    ("ex3", "NoBias", "ex3", "lambda_max"),
    ("ex3", "PushesOnTheLine", "ex3", "lambda_max"),
    ("ex3", "Zero", "ex3", "lambda_max"),
]

# (module, class, scenario family): correct laws computed another way than controllers/.
CORRECT = [
    ("ex1", "MinEnergy", "ex1_i"),
    ("ex1", "Avoid", "ex1_ii"),
    ("ex1", "Avoid", "ex1_avoid_ii"),
    ("ex2", "Cubic", "ex2_planar3r"),
    ("ex2", "Cubic", "ex2_rpr_scaled"),
    ("ex3", "Constrained", "ex3"),
]

_SEED = {"ex1_i": 11, "ex1_ii": 12, "ex1_avoid_ii": 13, "ex2_planar3r": 21, "ex2_rpr": 22,
         "ex2_rpr_scaled": 23, "ex3": 31}
_VARIANTS: dict[str, list[dict]] = {}


def family(name: str) -> list[dict]:
    if name not in _VARIANTS:
        # The avoidance run is long: its variants would not keep the obstacle on the path.
        _VARIANTS[name] = variants(name, _SEED[name])[: 1 if name == "ex1_avoid_ii" else None]
    return _VARIANTS[name]


@pytest.mark.parametrize(("module", "cls", "name", "check"), WRONG,
                         ids=[f"{m}.{c}@{n}" for m, c, n, _ in WRONG])
def test_wrong_law_fails_the_check_that_names_its_error(module, cls, name, check):
    law = spec(module, cls)
    exam, *drawn = family(name)
    assert exam == base(name)  # the scenario's own: its run is exam_run's
    ends = [exam_run(name, law), *(run(d, law) for d in drawn)]
    for data, r in zip([exam, *drawn], ends, strict=True):
        assert r.failure is None
        assert check in r.failed_checks, (data.get("name", name), r.failed_checks)


@pytest.mark.parametrize(("module", "cls", "name"), CORRECT,
                         ids=[f"{m}.{c}@{n}" for m, c, n in CORRECT])
def test_correct_law_of_a_user_gets_the_exam_laws_verdict(module, cls, name):
    law = spec(module, cls)
    exam, *drawn = family(name)
    assert exam == base(name)  # the scenario's own: its run of the user's law is exam_run's
    for data in (exam, *drawn):
        builtin = exam_run(name, None) if data is exam else run(data, None)
        user = exam_run(name, law) if data is exam else run(data, law)
        assert builtin.passed, (data.get("name", name), builtin.failed_checks)
        assert user.passed, (data.get("name", name), user.failed_checks)
        assert [c.name for c in user.checks] == [c.name for c in builtin.checks]


def test_quintic_of_another_design_passes_the_requirements_with_design_own():
    for data in family("ex2_planar3r"):
        own = run(data, spec("ex2", "Quintic"), design="own")
        assert own.passed, (data.get("name"), own.failed_checks)
        assert set(own.dropped) == {"q_f", "qddot_0"}
        assert {c.kind for c in own.checks} <= {"requirement", "model"}
        # Judged as the exam's design, its own q_f = q0 + 2 T qdot0 / 5 is not the cubic's.
        exam = run(data, spec("ex2", "Quintic"))
        assert set(exam.failed_checks) == {"q_f", "qddot_0"}
        q0, qdot0 = (np.array(data["initial"][k]) for k in ("q", "qdot"))
        T = data["controller"]["T"]
        np.testing.assert_allclose(exam.check("q_f").simulated, q0 + 0.4 * T * qdot0, atol=1e-3)


def test_a_wrong_law_fails_with_design_own_too():
    # design: own drops the exam's closed forms, not the requirements.
    r = run(family("ex2_planar3r")[0], spec("ex2", "Stretched"), design="own")
    assert "qdot_T" in r.failed_checks and "q_f" not in [c.name for c in r.checks]


def test_peak_joint_is_measured_not_assumed():
    # The last joint stopped over T/2 peaks at 1.67 A_max, on joint 2, not on i* = 0.
    r = exam_run("ex2_rpr_scaled", spec("ex2", "LastJointFaster"))
    c = r.check("peak_joint")
    assert (c.analytic, c.simulated, c.passed) == (0.0, 2.0, False)
    assert r.check("peak_accel_ratio").simulated == pytest.approx(2 * 1.5 / (3 * 0.6), abs=1e-9)


def test_peak_joint_off_by_one_is_not_i_star():
    # Joint 1 stopped over T'/3 peaks at 3 * 0.3 / 0.6 = 1.5 A_max: the peak is on joint 1,
    # next to i* = 0, and the check must tell the two apart.
    r = run(base("ex2_rpr_scaled"), spec("ex2", "MiddleJointFaster"))
    c = r.check("peak_joint")
    assert (c.analytic, c.simulated, c.passed) == (0.0, 1.0, False)
    assert r.check("peak_accel_ratio").simulated == pytest.approx(1.5, abs=1e-9)


def test_a_small_push_on_the_line_fails_lambda_max_alone():
    # 0.5 N across the line: 50 times the bound of 10 mN. The motion along the line is
    # kept, so lambda_max is the one requirement it fails (tau(0) differs, of course).
    r = exam_run("ex3", spec("ex3", "PushesOnTheLine"))
    c = r.check("lambda_max")
    failed = [x.name for x in r.checks if not x.passed and x.kind == "requirement"]
    assert failed == ["lambda_max"] and 0.4 < c.simulated < 0.6
    assert "tau_0" in r.failed_checks
    assert c.margin == pytest.approx(0.01 - c.simulated) and c.relation == "<="


README_USER = [("ex1_min_energy", "ex1_i"), ("ex1_avoid", "ex1_ii"), ("ex1_avoid", "ex1_avoid_ii"),
               ("ex2_stop_to_rest", "ex2_planar3r"), ("ex2_stop_to_rest", "ex2_rpr"),
               ("ex2_stop_to_rest", "ex2_rpr_scaled"), ("ex3_constrained", "ex3"),
               ("ex3_constrained", "ex3_q2_cubic")]


@pytest.mark.parametrize(("module", "name"), README_USER, ids=[f"{m}@{n}" for m, n in README_USER])
def test_laws_of_a_readme_reader_get_the_exam_laws_verdicts_through_the_cli(cli, module, name):
    # Written outside the package from the README's "Your own controller" alone.
    # The exam's law on the same file: its in-process run (the CLI's runner.run), shared
    # with test_correct_law_of_a_user_gets_the_exam_laws_verdict and the grading tests.
    law = f"{LAWS / 'readme_user' / module}.py:Law"
    theirs = cli("run", SCENARIOS / f"{name}.yaml", "--law", law, "--json", "--no-log")
    ours = exam_run(name, None)
    assert theirs.code == 0 and ours.passed, (theirs.err, ours.failed_checks)
    assert [(c["name"], c["passed"]) for c in json.loads(theirs.out)["checks"]] == \
        [(c.name, c.passed) for c in ours.checks]
