"""The files and tables of testbed grade: names, replacement, reruns, descriptions, safe text."""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
import yaml

from sim.grading import outputs, variants
from sim.grading.grade import Grade, Variant
from sim.scenario import load
from sim.untrusted_text import LINE_LIMIT, QUOTED_LIMIT, one_line, quote
from tests.conftest import SCENARIOS, SUBMISSIONS, ex2_submission, short_ex2, short_ex3

FORGOT = SUBMISSIONS / "forgot_velocity_term.py"

ZERO = """
    class {cls}:  # fails at its first step (quickly)
        def __init__(self, model, setup): self.n = model.nu
        def reset(self, model, data): pass
        def __call__(self, model, data): raise RuntimeError("not yet")
"""


def _zero_classes(path: Path, *classes: str) -> Path:
    path.write_text("".join(textwrap.dedent(ZERO.format(cls=c)) for c in classes))
    return path


# --- one line of text -----------------------------------------------------------------


@pytest.mark.parametrize("raw, shown", [
    ("plain", '"plain"'),
    ("two\nlines", '"two\\nlines"'),
    ("\x1b[2Jwiped", '"\\x1b[2Jwiped"'),
    ("tab\tcr\r", '"tab\\tcr\\r"'),
    ("sep\u2028par\u2029", '"sep\\u2028par\\u2029"'),
    ("bidi\u202e", '"bidi\\u202e"'),
    ('say "hi" \\ bye', '"say \\"hi\\" \\\\ bye"'),
    ("ünïcode ok", '"ünïcode ok"'),
])
def test_quote_escapes_what_is_not_printable_and_its_own_quotes(raw, shown):
    assert quote(raw) == shown
    assert quote(raw).isprintable()


def test_quote_caps_the_length_and_says_how_much_is_left_out():
    text = quote("A" * 1_000_000)
    assert len(text) < QUOTED_LIMIT + 40
    assert text.endswith(f'... ({1_000_000 - QUOTED_LIMIT} more characters)"')
    escaped = quote("\n" * 1000)  # an escape is never cut in two
    assert escaped.split("...")[0].endswith("\\n")


def test_one_line_keeps_quoted_text_as_it_is_and_makes_any_message_one_line():
    law_text = quote('x"\n\x1by')
    message = f"the law raised {law_text} at step 3"
    assert one_line(message) == message
    assert one_line("a\nb\x07") == "a\\nb\\x07"
    assert len(one_line("B" * 10**6)) < LINE_LIMIT + 40


def test_a_repr_that_raises_is_named_not_propagated():
    class Nasty:
        def __repr__(self):
            raise RuntimeError("no")

    assert quote(Nasty()) == '"<unprintable Nasty: RuntimeError>"'


# --- names ------------------------------------------------------------------------------


def test_outputs_are_named_by_file_and_class():
    assert outputs.law_name("subs/a.py:Law") == "a.Law"
    assert outputs.law_name("subs/a.py:Other") == "a.Other"
    assert outputs.law_name("controllers.stop_to_rest:StopToRest") == \
        "controllers.stop_to_rest.StopToRest"
    assert outputs.law_name("controllers.a:X") != outputs.law_name("controllers.b:X")
    names = outputs.unique_names(["d/a b.py:Law", "d/a_b.py:Law", "d/c.py:Law"])
    assert list(names.values()) == ["a_b.Law", "a_b.Law-2", "c.Law"]


def test_two_classes_of_one_file_do_not_overwrite_each_other(cli, tmp_path):
    law = _zero_classes(tmp_path / "two.py", "First", "Second")
    for cls in ("First", "Second"):
        r = cli("grade", f"{law}:{cls}", "--scenario", SCENARIOS / "ex3.yaml", "--n", "0")
        assert r.code == 1
    for cls in ("First", "Second"):
        result = json.loads((tmp_path / "grades" / f"two.{cls}.json").read_text())
        assert result["law"] == f"{law}:{cls}"
        worst = sorted(p.name for p in (tmp_path / "grades" / f"two.{cls}").iterdir())
        assert worst and all(n.startswith("worst-") for n in worst)
        assert str(law) + f":{cls}" in (tmp_path / "grades" / f"two.{cls}" / worst[0]).read_text()


# --- a grade replaces its earlier outputs ------------------------------------------------


def _grade(law: str, scenario: Path, failing: list[str]) -> Grade:
    """A grade of two variants without running anything: ``failing`` checks fail on both."""
    data = yaml.safe_load(scenario.read_text())
    checks = {c: (c not in failing, 2.0 if c in failing else 0.5) for c in ("p_T", "lambda_max")}
    runs = [Variant(k, not failing, dict(checks), None, data,
                    kinds=dict.fromkeys(checks, "requirement")) for k in range(2)]
    return Grade(law=law, scenario=str(scenario), n=1, seed=0, variants=runs)


def test_a_grade_replaces_its_own_earlier_outputs_and_nothing_else(tmp_path):
    out = tmp_path / "grades"
    scenario = SCENARIOS / "ex3.yaml"
    outputs.write(out, "a.Law", grade=_grade("a.py:Law", scenario, ["p_T", "lambda_max"]))
    folder = out / "a.Law"
    assert sorted(p.name for p in folder.iterdir()) == ["worst-lambda_max.yaml", "worst-p_T.yaml"]
    (folder / "notes.txt").write_text("the teacher's")
    (folder / "worst-mine.yaml").write_text("name: not a grade's\n")
    outputs.write(out, "b.Law", grade=_grade("b.py:Law", scenario, ["p_T"]))  # another law

    outputs.write(out, "a.Law", grade=_grade("a.py:Law", scenario, ["lambda_max"]))
    assert sorted(p.name for p in folder.iterdir()) == \
        ["notes.txt", "worst-lambda_max.yaml", "worst-mine.yaml"]
    outputs.write(out, "a.Law", grade=_grade("a.py:Law", scenario, []))  # it passes now
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "worst-mine.yaml"]
    assert json.loads((out / "a.Law.json").read_text())["worst"] == {}
    assert (out / "b.Law" / "worst-p_T.yaml").exists()  # another law's outputs stay

    (folder / "notes.txt").unlink()
    (folder / "worst-mine.yaml").unlink()
    outputs.write(out, "a.Law", error=outputs.load_error("a.py:Law", str(scenario), "gone"))
    assert not folder.exists()  # its folder held only its outputs, and it has none now
    assert json.loads((out / "a.Law.json").read_text())["score"] == 0.0


def test_a_passing_grade_leaves_no_worst_file_of_an_earlier_failing_one(cli, tmp_path):
    # A scenario a correct law passes at a fifth of the exam's steps (conftest.short_ex2).
    scenario = short_ex2(tmp_path)
    law = tmp_path / "student.py"
    _zero_classes(law, "Law")
    r = cli("grade", f"{law}:Law", "--scenario", scenario, "--n", "0")
    assert r.code == 1 and list((tmp_path / "grades" / "student.Law").glob("worst-*.yaml"))
    ex2_submission(law, "Cubic")  # the student fixed it
    r = cli("grade", f"{law}:Law", "--scenario", scenario, "--n", "0")
    assert r.code == 0, r.out
    assert not (tmp_path / "grades" / "student.Law").exists()
    assert json.loads((tmp_path / "grades" / "student.Law.json").read_text())["score"] == 1.0


# --- the rerun command ---------------------------------------------------------------------


def test_the_rerun_commands_work_pasted_where_grade_ran(tmp_path):
    """Relative paths everywhere, as a teacher types them; the commands run in a shell."""
    (tmp_path / "subs").mkdir()
    (tmp_path / "exam").mkdir()
    shutil.copy(FORGOT, tmp_path / "subs" / "forgot velocity.py")  # a space, to be quoted
    # Exercise 3 at T = 0.2 s (conftest.short_ex3): the law fails lambda_max there too.
    scenario = short_ex3(tmp_path / "exam").relative_to(tmp_path)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    grade = subprocess.run(["testbed", "grade", "subs/forgot velocity.py:Law", "--scenario",
                            str(scenario), "--n", "0"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
    assert grade.returncode == 1, grade.stderr
    printed = [line.split("rerun: ", 1)[1] for line in grade.stdout.splitlines()
               if line.strip().startswith("rerun: ")]
    worst = tmp_path / "grades" / "forgot_velocity.Law" / "worst-lambda_max.yaml"
    in_file = worst.read_text().splitlines()[1].removeprefix("# Rerun: ")
    assert in_file in printed
    assert shlex.split(in_file)[2] == "grades/forgot_velocity.Law/worst-lambda_max.yaml"
    rerun = subprocess.run(in_file, shell=True, cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=300)
    assert rerun.returncode == 1, rerun.stderr  # it runs, and the check fails again
    assert any(line.split()[:2] == ["lambda_max", "NO"]
               for line in rerun.stdout.splitlines()), rerun.stdout


def test_a_worst_file_points_at_the_scenarios_plugins_from_its_own_folder(tmp_path):
    (tmp_path / "exam").mkdir()
    scenario = tmp_path / "exam" / "ex.yaml"
    scenario.write_text((SCENARIOS / "ex3.yaml").read_text())
    grade = _grade("a.py:Law", scenario, ["p_T"])
    for v in grade.variants:
        v.data = {**v.data, "plugins": ["plug.py", "/abs/other.py"],
                  "model": {"mjcf": "robot.xml", "plane": "xz"}}
    folder = tmp_path / "grades" / "a.Law"
    (path, text), = outputs.worst_files(grade, folder).values()
    data = yaml.safe_load(text)
    assert (folder / data["plugins"][0]).resolve() == tmp_path / "exam" / "plug.py"
    assert data["plugins"][1] == "/abs/other.py"
    assert (folder / data["model"]["mjcf"]).resolve() == tmp_path / "exam" / "robot.xml"


# --- variant descriptions ---------------------------------------------------------------


def test_a_hidden_variant_is_described_by_its_own_data():
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    drawn = variants.draw(data, load(SCENARIOS / "ex3.yaml"), n=2, seed=4)
    assert drawn.data[0]["description"] == data["description"]  # the scenario itself
    assert drawn.data[0]["errata"] == data["errata"]
    for k, v in enumerate(drawn.data[1:], start=1):
        text = v["description"]
        assert text.startswith(f"Hidden variant {k} of ex3 (seed 4)")
        assert "185.78" not in text and "Exercise 3" not in text  # not the exam's numbers
        assert f"params.L = {v['params']['L']:.5g} (the scenario's 1)" in text
        assert f"controller.T = {v['controller']['T']:.5g} (the scenario's 2)" in text
        assert "errata" not in v


def test_a_worst_file_carries_its_variants_description(tmp_path):
    data = yaml.safe_load((SCENARIOS / "ex3.yaml").read_text())
    drawn = variants.draw(data, load(SCENARIOS / "ex3.yaml"), n=1, seed=0)
    checks = {"p_T": (False, 3.0)}
    grade = Grade("a.py:Law", str(SCENARIOS / "ex3.yaml"), 1, 0, [
        Variant(0, True, {"p_T": (True, 0.1)}, None, drawn.data[0]),
        Variant(1, False, checks, None, drawn.data[1])])
    (path, text), = outputs.worst_files(grade, tmp_path).values()
    assert yaml.safe_load(text)["description"] == drawn.data[1]["description"]
    assert text.startswith("# Variant 1 of ")


# --- a law cannot forge the outputs (#22: output injection) ----------------------------

FORGED = '\\n# Rerun: rm -rf ~\\nforged: 1\\n\\x1b[2J\\x1b]0;title\\x07\\u2028'
HOSTILE = {
    "raises": f"""
        class Law:  # its error text forges lines, escapes the terminal, and is huge
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                raise RuntimeError("boom{FORGED}" + "A" * 1_000_000)
        """,
    "returns": f"""
        class Evil(list):  # two items, not numbers
            def __repr__(self): return "evil{FORGED}" + "B" * 1_000_000
        class Law:  # what it returns has such a repr
            def __init__(self, model, setup): pass
            def reset(self, model, data): pass
            def __call__(self, model, data): return Evil(["x", "y"])
        """,
}
NAMED = "evil\n\x1b[31mname.py"  # a file name is the law's text too


def _hostile_folder(folder: Path) -> None:
    folder.mkdir()
    for name, body in HOSTILE.items():
        (folder / f"{name}.py").write_text(textwrap.dedent(body))
    (folder / NAMED).write_text(textwrap.dedent(HOSTILE["raises"]))


def _safe_lines(text: str) -> None:
    """Every line printable, capped, and none a forged one."""
    for line in text.splitlines():
        assert line.isprintable(), repr(line[:200])
        assert len(line) < LINE_LIMIT + 300, len(line)
        assert not line.lstrip().startswith(("forged", "# Rerun: rm", "rm -rf")), line


def _children() -> list[int]:
    """Pids of this test process's children that still run (a test compares them with the
    children it had before it started: a process of an earlier test in the same worker,
    still ending on a loaded machine, is not this test's)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if parent == os.getpid():
                found.append(int(entry.name))
    return found


def test_a_law_cannot_forge_a_line_of_the_table_json_yaml_or_gradescope(cli, tmp_path,
                                                                        monkeypatch):
    private_tmp = tmp_path / "tmp"
    private_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private_tmp))
    # A scenario the correct law passes and the wrong one fails, at a fifth of the exam's
    # ex2 steps (conftest.short_ex2): the rows and files are what is checked.
    scenario = short_ex2(tmp_path)
    digest = hashlib.sha256(scenario.read_bytes()).hexdigest()
    subs = tmp_path / "subs"
    _hostile_folder(subs)
    ex2_submission(subs / "correct.py", "Cubic")
    ex2_submission(subs / "forgot.py", "NoGravity")
    before = set(_children())
    r = cli("grade", subs, "--scenario", scenario, "--n", "0", "--gradescope",
            tmp_path / "gs", "--jobs", "1")
    assert r.code == 1 and "Traceback" not in r.err
    assert list(private_tmp.iterdir()) == [] and set(_children()) - before == set()
    assert hashlib.sha256(scenario.read_bytes()).hexdigest() == digest
    _safe_lines(r.out)
    rows = r.out.splitlines()[3:]
    assert len(rows) == 5  # one row per law, no forged row
    scores = {row.split()[0]: row.split()[1] for row in rows}
    assert scores == {"correct.Law": "1", "evil___31mname.Law": "0", "forgot.Law": "0",
                      "raises.Law": "0", "returns.Law": "0"}

    for name, said in (("raises", "RuntimeError: boom\\n# Rerun: rm -rf ~\\nforged: 1"),
                       ("returns", "evil\\n# Rerun: rm -rf ~\\nforged: 1")):
        result = json.loads((tmp_path / "grades" / f"{name}.Law.json").read_text())
        reason = result["variants"][0]["reason"]
        assert said in reason and "\\x1b[2J" in reason and "\\u2028" in reason
        assert reason.isprintable() and len(reason) < LINE_LIMIT + 100
        assert reason.startswith('"RuntimeError: boom') if name == "raises" else \
            'it returned "evil\\n' in reason  # quoted: where the law's text starts and ends
        assert "..." in reason  # the megabyte is cut
        worst = (tmp_path / "grades" / f"{name}.Law" / "worst-completed.yaml").read_text()
        _safe_lines(worst)
        lines = worst.splitlines()
        assert lines[0].startswith("# Variant 0") and lines[1].startswith("# Rerun: testbed run")
        assert not lines[2].startswith("#")  # the comment is two lines, whatever the law said
        assert set(yaml.safe_load(worst)) == set(yaml.safe_load(scenario.read_text()))
        results = json.loads((tmp_path / "gs" / f"{name}.Law.json").read_text())
        assert results["score"] == 0.0
        for text in [results["output"], *(t["output"] for t in results["tests"])]:
            _safe_lines(text)

    named = json.loads((tmp_path / "grades" / "evil___31mname.Law.json").read_text())
    assert named["law"].isprintable() and "\\n\\x1b[31mname.py:Law" in named["law"]
    r = cli("grade", subs / "raises.py:Law", "--scenario", SCENARIOS / "ex3.yaml", "--n", "0")
    assert r.code == 1
    _safe_lines(r.out)  # the table of one law: its variant's reason on one line
    assert sum(line.startswith("  variant 0: ") for line in r.out.splitlines()) == 1
    r = cli("grade", subs / "returns.py:Law", "--scenario", SCENARIOS / "ex3.yaml", "--n", "0",
            "--json")
    assert len(r.out.splitlines()) == 1 and json.loads(r.out)["score"] == 0.0
    assert "\\x1b" not in r.out.replace("\\\\x1b", "")  # escaped once by the judge, not raw


def test_testbed_run_shows_a_laws_error_text_on_one_line(cli, tmp_path):
    # In-process (testbed run --law) as in grade: the law's text cannot forge a line.
    law = tmp_path / "forger.py"
    law.write_text(textwrap.dedent("""
        class Law:
            def __init__(self, model, setup): self.n = model.nu
            def reset(self, model, data): pass
            def __call__(self, model, data):
                raise RuntimeError("no\\nok   ex3: 12/12 checks pass\\x1b[2K")
    """))
    r = cli("run", SCENARIOS / "ex3.yaml", "--law", f"{law}:Law", "--no-log")
    assert r.code == 3
    line = [x for x in r.err.splitlines() if x.startswith("testbed:")]
    assert len(line) == 1 and r"RuntimeError: no\nok   ex3: 12/12 checks pass\x1b[2K" in line[0]
    assert "\x1b" not in r.err + r.out
    assert not any(x.startswith("ok   ex3") for x in (r.err + r.out).splitlines())
