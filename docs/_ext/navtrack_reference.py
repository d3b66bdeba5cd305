"""Reference pages generated from the code: the scenario keys (from the
dataclass fields' metadata in diagrams/scenario.py), the keys of the output
files (diagrams/output_keys.py) and every command's flags (from its argparse
parser).

Directives, used in the Markdown pages as fenced blocks:

- ``navtrack-scenario-keys``: one table row per scenario key.
- ``navtrack-output-keys`` with an argument ``summary``, ``monte_carlo`` or
  ``comparison``.
- ``navtrack-command-flags`` with an argument, the module (``diagrams.X``).

A key or a flag without documentation is an error, which fails the build.
"""

import argparse
import dataclasses
import importlib
import types
import typing
from pathlib import Path

from docutils.parsers.rst import Directive
from sphinx.errors import ExtensionError

ROOT = Path(__file__).resolve().parents[2]
"""The repository's root."""

SIMULATOR_CONFIG_URL = (
    "https://drake.mit.edu/pydrake/pydrake.systems.analysis.html"
    "#pydrake.systems.analysis.SimulatorConfig"
)

COMMANDS = (
    "diagrams.paper_experiment",
    "diagrams.run_scenario",
    "diagrams.collision_spheres",
    "diagrams.analysis",
    "diagrams.monte_carlo",
    "diagrams.compare",
    "diagrams.lambda_study",
    "diagrams.scaling_study",
    "diagrams.qp_study",
    "diagrams.benchmark",
    "diagrams.harness",
    "diagrams.panda_station",
    "diagrams.lcm_controller",
    "diagrams.lcm_agreement",
)
"""Every runnable ``python -m diagrams.X`` script."""


class _Captured(Exception):
    def __init__(self, parser):
        super().__init__("parser captured")
        self.parser = parser


def command_parser(module: str) -> argparse.ArgumentParser:
    """The argparse parser that ``python -m <module>``'s main() builds.

    main() is called with parse_args replaced by one that hands back the
    parser, so nothing runs and no code outside main() states the flags.
    """
    main = importlib.import_module(module).main
    original = argparse.ArgumentParser.parse_args

    def capture(self, *args, **kwargs):
        raise _Captured(self)

    argparse.ArgumentParser.parse_args = capture
    try:
        main([]) if main.__code__.co_argcount else main()
    except _Captured as captured:
        return captured.parser
    finally:
        argparse.ArgumentParser.parse_args = original
    raise RuntimeError(f"{module}.main() returned without parsing arguments")


def _type_text(annotation) -> str:
    if isinstance(annotation, type) and not typing.get_args(annotation):
        return annotation.__name__
    text = str(annotation).replace("typing.", "")
    for module in ("diagrams.scenario.", "pydrake.systems.analysis."):
        text = text.replace(module, "")
    return text


def _record_type(annotation):
    """The dataclass a field holds (directly, in a list, or optional)."""
    if dataclasses.is_dataclass(annotation):
        return annotation, ""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is list and args and dataclasses.is_dataclass(args[0]):
        return args[0], "[i]"
    if origin in (typing.Union, types.UnionType):
        for option in args:
            if dataclasses.is_dataclass(option):
                return option, ""
    return None, ""


def _default_text(f) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "(none)"
    if dataclasses.is_dataclass(value):
        return "see its keys"
    if type(value).__name__ == "SimulatorConfig":
        return "see the description"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"`{value!r}`".replace("'", "")


def scenario_keys(schema=None, prefix: str = "") -> list[dict]:
    """Every key of the scenario file, depth first, with its documentation.

    Raises:
        ExtensionError: a field has no ``doc`` in its metadata.
    """
    if schema is None:
        from diagrams.scenario import Scenario

        schema = Scenario
    rows = []
    for f in dataclasses.fields(schema):
        name = f"{prefix}{f.name}"
        doc = f.metadata.get("doc")
        if not doc:
            raise ExtensionError(
                f"scenario key {name} ({schema.__name__}.{f.name}) has no "
                "documentation: give its field metadata=key(...)"
            )
        record, index = _record_type(f.type)
        rows.append(
            {
                "key": name,
                "type": _type_text(f.type),
                "default": "required"
                if f.metadata.get("required")
                else _default_text(f),
                "units": f.metadata.get("units", ""),
                "doc": doc,
                "check": f.metadata.get("check", ""),
                "drake": type_is_simulator_config(f.type),
            }
        )
        if record is not None:
            rows += scenario_keys(record, f"{name}{index}.")
    return rows


def type_is_simulator_config(annotation) -> bool:
    return getattr(annotation, "__name__", "") == "SimulatorConfig"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def scenario_table() -> str:
    lines = [
        "| key | type | default | units | what it does | refused by |",
        "|---|---|---|---|---|---|",
    ]
    for row in scenario_keys():
        doc = row["doc"]
        if row["drake"]:
            doc += f" Its keys: [Drake's SimulatorConfig]({SIMULATOR_CONFIG_URL})."
        cells = [
            f"`{row['key']}`",
            row["type"],
            row["default"],
            row["units"],
            doc,
            row["check"],
        ]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def output_keys(kind: str) -> dict:
    from diagrams import output_keys as keys

    tables = {
        "summary": keys.SUMMARY_KEYS,
        "monte_carlo": keys.MONTE_CARLO_KEYS,
        "comparison": keys.COMPARISON_KEYS,
    }
    if kind not in tables:
        raise ExtensionError(f"navtrack-output-keys: unknown table {kind!r}")
    return tables[kind]


def output_table(kind: str) -> str:
    lines = ["| key | what it holds |", "|---|---|"]
    for name, doc in output_keys(kind).items():
        if not doc:
            raise ExtensionError(f"{kind} key {name} has no documentation")
        lines.append(f"| `{_cell(name)}` | {_cell(doc)} |")
    if kind == "comparison":
        from diagrams.compare import DEFINITIONS

        lines += ["", "The metrics (`definitions`):", ""]
        lines += ["| metric | definition |", "|---|---|"]
        lines += [f"| `{k}` | {_cell(v)} |" for k, v in DEFINITIONS.items()]
        from diagrams.output_keys import COMPARISON_RUN_KEYS

        lines += ["", "The run metrics besides those:", ""]
        lines += ["| key | what it holds |", "|---|---|"]
        lines += [f"| `{k}` | {_cell(v)} |" for k, v in COMPARISON_RUN_KEYS.items()]
    return "\n".join(lines)


def command_flags(module: str) -> list[dict]:
    """The flags of a command: its options, from its parser.

    Raises:
        ExtensionError: a flag has no help text.
    """
    parser = command_parser(module)
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if not action.help or action.help == argparse.SUPPRESS:
            raise ExtensionError(f"{module}: {action.option_strings} has no help")
        names = action.option_strings or [action.dest]
        value = ""
        if action.nargs != 0:
            value = action.metavar or action.dest.upper()
        default = action.default
        if default in (None, False) or default == argparse.SUPPRESS:
            default = ""
        if isinstance(default, (str, Path)) and str(default).startswith(str(ROOT)):
            # a file of the repository, as the reader's checkout has it
            default = Path(default).relative_to(ROOT).as_posix()
        rows.append(
            {
                "flags": names,
                "value": value,
                "default": "" if action.required else default,
                "required": action.required,
                "help": action.help % {"default": action.default}
                if "%(" in action.help
                else action.help,
            }
        )
    return rows


def flags_table(module: str) -> str:
    parser = command_parser(module)
    description = (parser.description or "").strip().split("\n\n")[0]
    lines = [
        " ".join(description.split()),
        "",
        "| flag | value | default | what it does |",
        "|---|---|---|---|",
    ]
    for row in command_flags(module):
        flags = ", ".join(f"`{f}`" for f in row["flags"])
        default = "required" if row["required"] else row["default"]
        default = f"`{default}`" if default not in ("", "required") else default
        cells = [flags, row["value"], default, row["help"]]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


class _MarkdownDirective(Directive):
    has_content = False

    def markdown(self) -> str:
        raise NotImplementedError

    def run(self):
        from docutils import nodes

        container = nodes.container()
        text = self.markdown()
        self.state.nested_parse(
            _string_list(text, self.state.document.current_source),
            self.content_offset,
            container,
        )
        return container.children


def _string_list(text: str, source):
    from docutils.statemachine import StringList

    return StringList(text.splitlines(), source=source)


class ScenarioKeys(_MarkdownDirective):
    def markdown(self) -> str:
        return scenario_table()


class OutputKeys(_MarkdownDirective):
    required_arguments = 1

    def markdown(self) -> str:
        return output_table(self.arguments[0])


class CommandFlags(_MarkdownDirective):
    required_arguments = 1

    def markdown(self) -> str:
        return flags_table(self.arguments[0])


def setup(app):
    app.add_directive("navtrack-scenario-keys", ScenarioKeys)
    app.add_directive("navtrack-output-keys", OutputKeys)
    app.add_directive("navtrack-command-flags", CommandFlags)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
