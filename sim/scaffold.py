"""Files a user starts from: the packaged examples, a first law, a plug-in package.

- :func:`copy_examples` (``testbed examples DIR``): the built-in scenarios, the sweeps
  and the example submissions, copied into DIR to edit;
- :func:`new_law` (``testbed new law EXERCISE FILE.py``): a law file for an exercise, its
  docstring listing every ``setup`` key the exercise hands the law (with units and the
  scenario's values) and the MuJoCo 4 calls a law needs, its command left to write;
- :func:`new_plugin` (``testbed new plugin NAME DIR``): a plug-in package (robot,
  exercise, law, scenario, tests) that ``pip install -e DIR`` installs.

Nothing is half-written: every target is checked before the first file is written, and
an existing file is never overwritten.
"""

from __future__ import annotations

import ast
import inspect
import keyword
import re
import shutil
import string
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from sim import resources
from sim.errors import ScenarioError
from sim.law import SETUP_KEYS
from sim.scenario import load


def _refuse_existing(targets: Iterable[Path]) -> None:
    for target in targets:
        if target.exists():
            raise ScenarioError("exists already; expected a new file (nothing was written)",
                                source=str(target))


def _write_all(files: Mapping[Path, str | Path]) -> list[Path]:
    """Write text (a str) or copy a file (a Path) to each target, after checking them all."""
    _refuse_existing(files)
    for target, content in files.items():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(content, Path):
                shutil.copyfile(content, target)
            else:
                target.write_text(content, encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(f"cannot write: {exc.strerror or exc}", source=str(target)) from None
    return list(files)


# --- testbed examples ----------------------------------------------------------------


def copy_examples(dest: str | Path) -> list[Path]:
    """Copy the built-in scenarios (with sweeps/) and the example submissions into ``dest``.

    ``dest/scenarios/*.yaml``, ``dest/scenarios/sweeps/*.yaml``, ``dest/submissions/*.py``.

    Returns:
        The files written.

    Raises:
        ScenarioError: one of the files exists already, or cannot be written.
    """
    dest = Path(dest)
    files: dict[Path, str | Path] = {}
    for folder in ("scenarios", "submissions"):
        src = resources.path(folder)
        for path in sorted(src.rglob("*")):
            if path.is_file() and path.suffix in (".yaml", ".py") and "__pycache__" not in path.parts:
                files[dest / folder / path.relative_to(src)] = path
    return _write_all(files)


# --- testbed new law -------------------------------------------------------------------


def field_comments(cls: type) -> dict[str, str]:
    """The comment of each field of a pydantic model (its unit and meaning).

    ``l1: Positive = 0.45  # [m] link 1 length`` gives ``{"l1": "[m] link 1 length"}``;
    a field without a trailing comment takes the comment lines just above it. The
    classes of the MRO are read, the nearest one's comment wins.
    """
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass.__module__.startswith(("pydantic", "builtins")):
            continue
        try:
            lines, _ = inspect.getsourcelines(klass)
        except (OSError, TypeError):
            continue
        tree = ast.parse(textwrap.dedent("".join(lines)))
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node in body:
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                line = lines[node.end_lineno - 1 if node.end_lineno else node.lineno - 1]
                comment = line.partition("  # ")[2].strip()
                comment = re.sub(r"\s*# noqa.*$", "", comment)
                above = node.lineno - 2
                while not comment and above >= 0 and lines[above].strip().startswith("#"):
                    above -= 1  # no trailing comment: the comment block just above it
                if not comment and above < node.lineno - 2:
                    comment = " ".join(x.strip().lstrip("# ") for x in lines[above + 1:node.lineno - 1])
                if comment:
                    out[node.target.id] = comment
    return out


def _value(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _section_lines(key: str, values: Any, schema: type | None, indent: str) -> list[str]:
    """``setup[key]`` and, for a mapping, one line per entry with its comment."""
    if not isinstance(values, dict):
        return [f'{indent}setup["{key}"]: {_value(values)}']
    comments = field_comments(schema) if schema is not None else {}
    lines = [f'{indent}setup["{key}"]: a dict']
    for name, v in values.items():
        head = f"{indent}    {name}: {_value(v)}"
        note = comments.get(name, "")
        if note and len(head) + 2 + len(note) > 84:  # the block is indented by 4 more
            lines.append(head)
            lines += textwrap.wrap(note, 84, initial_indent=f"{indent}        ",
                                   subsequent_indent=f"{indent}        ")
        else:
            lines.append(f"{head}  {note}" if note else head)
    return lines


# The setup's keys of one value, each shown with its meaning (the others are sections).
_GENERAL = {k: SETUP_KEYS[k] for k in ("model", "timestep", "control_period", "duration")}


def scenario_of(exercise: str) -> Path | None:
    """The first built-in scenario of ``exercise`` that expects no failure (by name), or None."""
    from sim import registry  # mujoco, which the exercises import: not for testbed examples

    record = registry.get(exercise)
    for path in sorted(resources.scenarios().glob("*.yaml")):
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        ctype = (data.get("controller") or {}).get("type") if isinstance(data, dict) else None
        if ctype in record.controllers and not data.get("expect"):
            return path
    return None


def law_text(exercise: str, scenario: str | Path | None = None) -> str:
    """The text of a new law file for ``exercise``, its setup read from a scenario.

    Args:
        exercise: a registered exercise (ex1, ex2, ex3, or a plug-in's).
        scenario: a scenario of that exercise whose set-up the docstring shows; default
            the exercise's first built-in scenario.

    Raises:
        ScenarioError: unknown exercise, no scenario for it, or a scenario of another one.
    """
    from sim import registry, runner  # mujoco, which both import: not for testbed examples

    names = [e.name for e in registry.all_exercises()]
    if exercise not in names:
        raise ScenarioError(f"unknown exercise {exercise!r}; expected one of {', '.join(names)}",
                            key="EXERCISE")
    record = registry.get(exercise)
    path = Path(scenario) if scenario is not None else scenario_of(exercise)
    if path is None:
        raise ScenarioError(f"expected --scenario FILE: exercise {exercise!r} has no built-in "
                            "scenario to read its set-up from", key="--scenario")
    sc = load(path)
    if sc.exercise.name != exercise:
        raise ScenarioError(f"expected a scenario of exercise {exercise!r}, got one of "
                            f"{sc.exercise.name!r}", source=str(path), key="controller.type")
    prepared = runner.prepare(sc)
    exp, robot = prepared.experiment, prepared.robot
    setup: dict[str, Any] = exp.setup
    schemas: dict[str, type | None] = {
        "params": type(robot.params), "controller": type(sc.controller), "initial": type(sc.initial),
        **{name: _schema_of(sc.section(name)) for name in record.sections}}
    doc = [f'setup["{k}"]: {_value(v)}  {_GENERAL[k]}' for k, v in setup.items() if k in _GENERAL]
    for key, values in setup.items():
        if key not in _GENERAL:
            doc += _section_lines(key, values, schemas.get(key), "")
    controller = exp.controller
    size = int(getattr(controller, "command_size", robot.model.nu))
    what = " ".join(para.replace("\n", " ") for para in
                    re.split(r"\n\n", inspect.getdoc(type(controller)) or "")
                    if not para.startswith(("Args:", "Attributes:")))
    command = "\n".join(textwrap.wrap(f"The command: {size} numbers. {what}", 88))
    site = "ee" if _has_site(robot.model, "ee") else None
    template = string.Template(_LAW_TEMPLATE)
    return template.substitute(
        exercise=exercise, scenario=path.name,
        title="\n".join(textwrap.wrap(record.title[:1].upper() + record.title[1:] + ".", 88)),
        setup=textwrap.indent("\n".join(doc), "    "),
        size=size, command=command, robot=robot.name,
        joints=", ".join(robot.joints), actuators=", ".join(robot.definition.actuators)
        if robot.definition is not None else "",
        site_init=(f'        self.site = model.site("{site}").id  # the end effector P\n'
                   "        self.J = np.zeros((3, model.nv))  # (3, nv) dp/dq of the site [m/rad | 1]\n"
                   if site else ""),
        site_del=", p" if site else "",
        site_call=("        mujoco.mj_jacSite(model, data, self.J, None, self.site)  # J(q) of P\n"
                   "        p = data.site_xpos[self.site]  # (3,) P in the world [m]\n"
                   if site else ""),
    )


def _schema_of(section: Any) -> type | None:
    return None if section is None else type(section)


def _has_site(model: Any, name: str) -> bool:
    import mujoco

    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0


_LAW_TEMPLATE = '''"""My law for exercise $exercise.

$title

Run it on a scenario of the exercise (here the built-in $scenario):

    testbed run SCENARIO.yaml --law THIS_FILE.py:Law

The testbed builds the law once, ``Law(model, setup)``, calls ``reset(model, data)`` at
t = 0 after mj_forward, then ``law(model, data)`` at the start of each control period,
after mj_step1: positions, velocities, the factorized mass matrix, ``qfrc_bias`` and the
Jacobians are those of the current state. As written it returns zeros: the checks fail
(a clear failing verdict) until the command below is yours.

setup (plain dicts, lists and floats; the values are those of $scenario):
$setup

The robot ($robot): joints $joints (qpos order);
actuators $actuators (ctrl order).
$command
"""

import mujoco
import numpy as np


class Law:
    """My law for $exercise (the sim.law contract)."""

    def __init__(self, model, setup):
        self.params = setup["params"]  # the robot's parameters (see above)
        self.controller = setup["controller"]  # the scenario's controller section
        self.M = np.zeros((model.nv, model.nv))  # (nv, nv) mass matrix
        self.command = np.zeros($size)
$site_init
    def reset(self, model, data):
        """Called once at t = 0, after mj_forward."""
        self.t0 = data.time

    def __call__(self, model, data):
        """The command at the current state (after mj_step1)."""
        t = data.time - self.t0  # [s]
        q, qdot = data.qpos, data.qvel  # the state [rad | m], [rad/s | m/s]
        mujoco.mj_fullM(model, data, self.M)  # M(q); MuJoCo 4 has no data.qM
        bias = data.qfrc_bias  # (nv,) c(q, qdot) + g(q)
$site_call        # TODO: the exercise's law, from t, q, qdot, M, bias... into self.command.
        del t, q, qdot, bias$site_del
        return self.command
'''


def new_law(exercise: str, file: str | Path, *, scenario: str | Path | None = None) -> Path:
    """Write a new law file for ``exercise`` (see :func:`law_text`); returns its path.

    Raises:
        ScenarioError: the file exists, cannot be written, or :func:`law_text` refuses.
    """
    path = Path(file)
    if path.suffix != ".py":
        raise ScenarioError(f"expected a .py file name, got {path.name!r}", key="FILE")
    _refuse_existing([path])
    text = law_text(exercise, scenario)
    _write_all({path: text})
    return path


# --- testbed new plugin ----------------------------------------------------------------


def new_plugin(name: str, dest: str | Path) -> list[Path]:
    """Write a plug-in package ``name`` into the folder ``dest``; returns the files.

    ``name`` is a Python package name (lowercase letters, digits, underscores). The package
    brings a robot ``<name>_arm`` (a planar 2R arm, an MJCF file), an exercise ``<name>``
    (computed-torque tracking; its checks: the closed-form error dynamics, and its
    controller type is named after the package), the reference law, a scenario and
    tests. ``pip install -e DEST`` installs
    it; ``testbed run DEST/<name>/scenarios/<name>.yaml`` runs it.

    Raises:
        ScenarioError: a bad name, or a file that exists already.
    """
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name) or keyword.iskeyword(name):
        raise ScenarioError(f"expected a package name (lowercase letters, digits, _), got {name!r}",
                            key="NAME")
    dest = Path(dest)
    template = resources.path("plugin_template")
    mapping = {"name": name, "Name": "".join(w.capitalize() for w in name.split("_"))}
    files: dict[Path, str | Path] = {}
    for path in sorted(template.rglob("*.tmpl")):
        rel = Path(str(path.relative_to(template)).replace("NAME", name).removesuffix(".tmpl"))
        files[dest / rel] = string.Template(path.read_text(encoding="utf-8")).substitute(mapping)
    return _write_all(files)
