"""Reference pages written from the code when the site is built.

- ``_generated/cli.md``: ``testbed --help`` of each command and the exit-status table
  (sim.cli.EXIT_STATUS);
- ``_generated/schema.md``: the scenario schema, from the pydantic models of the
  scenario, of each robot's parameters and of each exercise's controller types and
  sections (their fields, types, defaults and the units of their comments);
- ``_generated/errata.md``: the errata table (sim.errata.ERRATA).

The pages that show them include these files, so the reference cannot drift from the code.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Any


def _help(argv: list[str]) -> str:
    from sim.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main([*argv, "--help"])
    return out.getvalue().rstrip()


def cli_page() -> str:
    """Every command's --help and the exit-status table, as Markdown."""
    from sim.cli import build_parser, exit_status_markdown

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    parts = ["## testbed", "", "```text", _help([]), "```", ""]
    for name, p in sub.choices.items():
        parts += [f"## testbed {name}", "", "```text", _help([name]), "```", ""]
        nested = [a for a in p._actions if a.__class__.__name__ == "_SubParsersAction"]
        for action in nested:
            for child in action.choices:
                parts += [f"### testbed {name} {child}", "", "```text", _help([name, child]), "```", ""]
    parts += ["## Exit status", "", exit_status_markdown(), ""]
    return "\n".join(parts)


def _type_name(annotation: Any) -> str:
    text = getattr(annotation, "__name__", None) if not hasattr(annotation, "__args__") else None
    text = text or str(annotation)
    for noise in ("typing.", "sim.params.", "sim.scenario.", "Annotated[", "NoneType"):
        text = text.replace(noise, "None" if noise == "NoneType" else "")
    return text.replace("|", "\\|")


def fields_table(cls: type) -> str:
    """A Markdown table of a pydantic model's fields: key, type, default, unit and meaning."""
    from pydantic_core import PydanticUndefined

    from sim.scaffold import field_comments

    notes = field_comments(cls)
    rows = ["| key | type | default | unit, meaning |", "|---|---|---|---|"]
    for name, field in cls.model_fields.items():
        if field.default is PydanticUndefined and field.default_factory is None:
            default = "required"
        elif field.default_factory is not None:
            default = f"`{field.default_factory()!r}`"
        else:
            default = f"`{field.default!r}`"
        kind = _type_name(field.annotation).split("[")[0] if "Annotated" in str(field.annotation) \
            else _type_name(field.annotation)
        rows.append(f"| `{name}` | {kind} | {default} | {notes.get(name, '').replace('|', '/')} |")
    return "\n".join(rows)


def schema_page() -> str:
    """The scenario schema: the top-level keys, each robot's params, each exercise's keys."""
    from sim import registry, robots
    from sim.scenario import Initial, Scenario

    parts = ["## Top-level keys", "", fields_table(Scenario), "",
             "## `initial`", "", fields_table(Initial), ""]
    parts += ["## `params`: the robots", ""]
    for name in robots.names():
        robot = robots.get(name)
        parts += [f"### `model: {name}`", "", (robot.doc or (robot.params.__doc__ or "")).strip(),
                  "", fields_table(robot.params), ""]
    parts += ["## `controller` and sections: the exercises", ""]
    for ex in registry.all_exercises():
        parts += [f"### Exercise `{ex.name}`", "", ex.title, ""]
        for ctype, entry in ex.controllers.items():
            parts += [f"#### `controller.type: {ctype}`", "",
                      f"The exam's law: `{entry.law}`.", "", fields_table(entry.config), ""]
        for section, annotation in ex.sections.items():
            cls = next((a for a in getattr(annotation, "__args__", (annotation,))
                        if hasattr(a, "model_fields")), None)
            if cls is not None:
                parts += [f"#### Section `{section}`", "", fields_table(cls), ""]
    return "\n".join(parts)


def errata_page() -> str:
    """The errata of the printed solution, one row each."""
    from sim.errata import ERRATA

    rows = ["| id | exercise | the printed form against the correct one |", "|---|---|---|"]
    rows += [f"| {e.id} | {e.exercise} | {e.summary.replace('|', '/')} |" for e in ERRATA]
    return "\n".join(rows) + "\n"


def write_all(folder: Path) -> None:
    """Write the generated pages into ``folder`` (only files whose text changed)."""
    folder.mkdir(exist_ok=True)
    for name, make in (("cli.md", cli_page), ("schema.md", schema_page), ("errata.md", errata_page)):
        path = folder / name
        text = make()
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def _on_init(app: Any) -> None:
    write_all(Path(app.srcdir) / "_generated")


def setup(app: Any) -> dict[str, Any]:
    """The Sphinx extension: write the generated pages before the sources are read."""
    app.connect("builder-inited", _on_init)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
