"""Gradescope's autograder ``results.json`` of a grade.

The fields are those of Gradescope's published format (the autograder specification's
"Output format"): at the top ``score``, ``execution_time``, ``output``, ``visibility``
and ``tests``; per test ``name``, ``score``, ``max_score``, ``status``, ``output`` and
``visibility``. The format has no top-level ``max_score``: the maximum is the sum of the
tests' ``max_score``.

Points (a rubric, the scenario's optional ``grading:`` section, sim.scenario.Grading):

- only requirement and design checks carry points, ``grading.weights[name]`` each
  (default 1); model facts (``q_0``, ``M_q0``, ...) and answers judge the robot or the
  teacher's numbers, not the law, and are reported in the top-level ``output``;
- a check's points are shared between the scenario and the hidden variants in
  proportion to their number (1 and n of n + 1): one test for the scenario (visible),
  one for the hidden variants (``after_published``, shown when the grades are
  published), each scoring its share times the fraction of its variants that passed;
- ``score`` is the sum of the tests' scores, so the two never disagree.

Nothing visible before publication depends on a hidden variant: the visible tests and
the top-level output speak of the scenario only (``grading.visibility:
after_published`` hides the total score too, since it counts the hidden variants).
"""

from __future__ import annotations

from typing import Any

from sim.errors import ScenarioError
from sim.grading.grade import COMPLETED, Grade, Variant
from sim.grading.outputs import worst_variant
from sim.untrusted_text import one_line

POINT_KINDS = ("requirement", "design")  # the checks that judge the law
DIGITS = 6  # points are rounded to this many decimals (the score is their sum)


def _kinds(g: Grade) -> dict[str, str]:
    """Check name -> kind, over every variant that has checks."""
    out: dict[str, str] = {}
    for v in g.variants:
        out.update(v.kinds)
    return out


def _rubric(g: Grade) -> tuple[dict[str, Any], str]:
    """The scenario's ``grading:`` mapping (from the data read before the runs), its file."""
    data = g.variants[0].data if g.variants else {}
    section = data.get("grading") or {}
    return (section if isinstance(section, dict) else {}), g.scenario


def weights(g: Grade) -> dict[str, float]:
    """Check -> points for the checks that carry them, in the exercise's order.

    Raises:
        ScenarioError: a weight names a check the runs do not have, or a model fact or
            an answer (key ``grading.weights.<name>``).
    """
    section, source = _rubric(g)
    given: dict[str, float] = {str(k): float(x) for k, x in (section.get("weights") or {}).items()}
    kinds = _kinds(g)
    if kinds:  # the runs say which checks there are (none when every variant crashed)
        for name in given:
            if name not in kinds:
                raise ScenarioError(f"expected the name of a check ({', '.join(kinds)}), got "
                                    f"{name!r}", source=source, key=f"grading.weights.{name}")
            if kinds[name] not in POINT_KINDS and given[name] > 0:
                raise ScenarioError(f"expected a requirement or design check, got the "
                                    f"{kinds[name]} check {name!r}: it judges the robot or "
                                    f"the answers, not the law", source=source,
                                    key=f"grading.weights.{name}")
    out = {name: given.get(name, 1.0) for name, kind in kinds.items() if kind in POINT_KINDS}
    for name, w in given.items():  # a rubric's checks keep their points on a crashed run
        out.setdefault(name, w)
    return {name: w for name, w in out.items() if w > 0}


def _passed(v: Variant, name: str) -> bool:
    return v.checks.get(name, (False, 0.0))[0]


def _why(v: Variant) -> str:
    """Why variant ``v`` failed, on one line."""
    if v.reason is not None:
        return one_line(v.reason)
    return f"failed {', '.join(v.failed_checks)}"


def _hidden(variants: list[Variant]) -> str:
    return f"{len(variants)} hidden variant{'' if len(variants) == 1 else 's'}"


def _test(name: str, score: float, max_score: float, output: str, visibility: str
          ) -> dict[str, Any]:
    return {"name": name, "score": score, "max_score": max_score,
            "status": "passed" if score >= max_score else "failed",
            "output": output, "visibility": visibility}


def _facts(g: Grade, variants: list[Variant], points: dict[str, float]) -> str:
    """One line per check without points (model facts, answers) over ``variants``."""
    kinds = _kinds(g)
    lines = []
    for name in g.check_names:
        if name == COMPLETED or name in points or name not in kinds:
            continue
        good = sum(_passed(v, name) for v in variants)
        lines.append(f"{name} ({kinds[name]}, no points): passed on {good} of {len(variants)}")
    return "\n".join(lines)


def gradescope(g: Grade) -> dict[str, Any]:
    """Gradescope's results.json of a grade (the module's docstring says how).

    Raises:
        ScenarioError: a bad ``grading.weights`` (see :func:`weights`).
    """
    points = weights(g)
    total = len(g.variants)
    scenario, hidden = g.variants[:1], g.variants[1:]
    tests: list[dict[str, Any]] = []
    for name, w in points.items():
        for group, visibility, label in ((scenario, "visible", "the scenario"),
                                         (hidden, "after_published", _hidden(hidden))):
            if not group:
                continue
            share = w * len(group) / total
            good = [v for v in group if _passed(v, name)]
            score = round(share * len(good) / len(group), DIGITS)
            bad = [v for v in group if not _passed(v, name)]
            text = f"passed on {len(good)} of {len(group)}"
            if bad:
                worst = worst_variant(Grade(law=g.law, scenario=g.scenario, n=g.n, seed=g.seed,
                                            variants=bad), name)
                assert worst is not None
                text += f"; worst: variant {worst.index} ({_why(worst)})"
            tests.append(_test(f"{name} ({label})", score, round(share, DIGITS), text,
                               visibility))
    if hidden:
        lines = []
        for v in hidden:
            what = "passed" if v.passed else _why(v)
            lines.append(f"variant {v.index}: {what}; {one_line(v.data.get('description', ''))}")
        facts = _facts(g, hidden, points)
        tests.append(_test(f"the {_hidden(hidden)}", 0.0, 0.0,
                           "\n".join(lines + ([facts] if facts else [])), "after_published"))
    if not points:  # no check ran anywhere and no rubric: nothing to give points to
        tests.append(_test(COMPLETED, 0.0, 0.0, "no variant ran to its end", "visible"))
    first = g.variants[0]
    head = f"the scenario: {'passed' if first.passed else _why(first)}"
    facts = _facts(g, scenario, points)
    rubric, _ = _rubric(g)
    return {"score": round(sum(t["score"] for t in tests), DIGITS),
            "execution_time": round(g.wall_time),
            "output": "\n".join([f"{head} ({_hidden(hidden)}: results when the grades are "
                                 "published)", *([facts] if facts else [])]),
            "visibility": rubric.get("visibility", "visible"),
            "tests": tests}


def unloadable(error: str) -> dict[str, Any]:
    """The results.json of a law that could not be loaded: score 0, and why (visible)."""
    why = one_line(error)
    return {"score": 0.0, "execution_time": 0, "output": f"the law could not be loaded: {why}",
            "visibility": "visible",
            "tests": [_test("the law loads", 0.0, 0.0, why, "visible")]}
