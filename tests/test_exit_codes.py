"""Every command: a bad argument is one line on stderr, status 2, no traceback; the exit
statuses are listed in ``testbed --help`` and in the docs' CLI page, from one table."""

from __future__ import annotations

import sys

import pytest

from sim import cli, errors
from tests.conftest import ROOT, SCENARIOS, run_subprocess

COMMANDS = ("run", "check", "report", "play", "sweep", "bench", "grade", "derive", "examples", "new")

# (arguments, text the one line must hold)
BAD = [
    (["run", "missing.yaml"], "testbed: missing.yaml: no such file"),
    (["run"], "testbed run: the following arguments are required: file (see testbed run --help)"),
    (["run", SCENARIOS / "ex1_i.yaml", "--frob"], "testbed: unrecognized arguments: --frob"),
    (["check", "no_such_folder"], "testbed: no_such_folder: expected a folder of scenario files"),
    (["report", "no_such_folder"], "testbed: no_such_folder: expected a folder of scenario files"),
    (["play", "missing.rrd"], "testbed: missing.rrd: no such file"),
    (["sweep", SCENARIOS / "ex3.yaml", "--n", "0"], "ex3.yaml: --n: expected at least 1 episode, "
                                                     "got 0"),
    (["sweep", SCENARIOS / "ex3.yaml", "--workers", "0"], "--workers: expected at least 1 worker, "
                                                           "got 0"),
    (["sweep", SCENARIOS / "ex3.yaml", "--address", "auto"], "--address: expected --backend ray "
                                                              "with an address, got --backend local"),
    (["sweep", SCENARIOS / "ex2_rpr.yaml", "--n", "abc"], "testbed sweep: argument --n: invalid int "
                                                          "value: 'abc' (see testbed sweep --help)"),
    (["bench", "--rounds", "3"], "testbed: unrecognized arguments: --rounds 3 (see testbed --help)"),
    (["grade", "nowhere.py:Law", "--scenario", SCENARIOS / "ex3.yaml"],
     "testbed: nowhere.py: cannot read the law file"),
    (["derive", "scara"], "testbed: model: unknown model 'scara'; expected one of rpr"),
    (["examples"], "testbed examples: the following arguments are required: dir"),
    (["new", "law", "ex7", "x.py"], "testbed: EXERCISE: unknown exercise 'ex7'; expected one of"),
    (["new", "robot"], "testbed new: argument what: invalid choice: 'robot'"),
    (["frob"], "testbed: argument command: invalid choice: 'frob'"),
]


@pytest.mark.parametrize(("args", "text"), BAD, ids=[" ".join(map(str, a[0][:1] + a[0][2:]))
                                                     for a in BAD])
def test_a_bad_argument_is_one_line_status_2_no_traceback(tmp_path, capsys, monkeypatch, args, text):
    # In-process (sim.cli.main, as the console script calls it): the check is the exit
    # status and the output; the subprocess cases below keep the real entry point.
    monkeypatch.chdir(tmp_path)
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exc:  # argparse's refusals exit, as the console script's would
        code = exc.code
    r = capsys.readouterr()
    _assert_one_line_refusal(code, r.out, r.err, text, tmp_path)


# The entry point itself, in its own process: a refusal by argparse at the top level and
# in a subcommand, and one by the library (a TestbedError), each without a traceback.
SUBPROCESS = [BAD[0], BAD[8], BAD[-1]]


@pytest.mark.parametrize(("args", "text"), SUBPROCESS,
                         ids=[" ".join(map(str, a[0][:1] + a[0][2:])) for a in SUBPROCESS])
def test_a_bad_argument_of_the_console_script_is_one_line_status_2(tmp_path, args, text):
    r = run_subprocess(*args, cwd=tmp_path)
    _assert_one_line_refusal(r.code, r.out, r.err, text, tmp_path)


def _assert_one_line_refusal(code, out, err, text, folder):
    assert code == errors.EXIT_BAD_INPUT
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert text in lines[0]
    assert not list(folder.iterdir()), "a refused command wrote files"


def test_every_command_is_covered_by_the_table_and_the_bad_argument_cases():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)
    in_table = {c for c, _, _ in cli.EXIT_STATUS} - {"every command"}
    assert in_table == set(COMMANDS)
    assert {a[0] for a, _ in BAD} >= set(COMMANDS)
    for c in COMMANDS:
        assert (c, 0) in {(row[0], row[1]) for row in cli.EXIT_STATUS}, c


def test_help_epilog_and_readme_list_every_status(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert cli.exit_status_text() in out
    for command, _, meaning in cli.EXIT_STATUS:
        assert f"  {command}" in out and meaning.split()[0] in out
    # The docs' CLI page includes the page written from EXIT_STATUS when the site is built.
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    try:
        import testbed_docs
    finally:
        sys.path.pop(0)
    assert cli.exit_status_markdown() in testbed_docs.cli_page()
    page = (ROOT / "docs" / "reference" / "cli.md").read_text(encoding="utf-8")
    assert "```{include} ../_generated/cli.md" in page
