"""The documentation: the Sphinx build, the generated references, and every
example of the README and of the pages in docs/.

- The site builds with ``-W`` (a warning fails) from the sources alone.
- Every scenario key (walking the Scenario dataclass), every key of the
  summary.json of a run of each shipped scenario, and every flag of every
  command is in its reference page.
- Every ``python`` block runs (the tutorial's run in tests/test_tutorial.py,
  in order, with its files in a home folder of their own). Every
  ``python -m diagrams.X`` command runs ``--help`` and has the flags it uses.
- Every figure a page shows exists and its section names the command that
  writes it.
"""

import argparse
import dataclasses
import html
import json
import re
import subprocess
import sys
import textwrap
import types
import typing
import warnings
from pathlib import Path

import pytest

from tests.conftest import REPO, SUMMARY_KEYS

DOCS = REPO / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)
TUTORIAL = DOCS / "tutorial" / "own_robot.md"
DOCUMENTS = [REPO / "README.md", *PAGES]

sys.path.insert(0, str(DOCS / "_ext"))
from navtrack_reference import command_parser  # noqa: E402


def _text_of(page: Path) -> str:
    """A built page's text, tags removed and entities decoded."""
    return html.unescape(re.sub(r"<[^>]+>", "", page.read_text()))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The HTML site, built once with -W from the repository's docs/."""
    out = tmp_path_factory.mktemp("site")
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(DOCS), str(out)],
        cwd=tmp_path_factory.getbasetemp(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    return out


def test_the_site_builds_without_a_warning(site):
    assert "WARNING" not in (site / "index.html").read_text()
    for page in PAGES:
        built = site / page.relative_to(DOCS).with_suffix(".html")
        assert built.is_file(), f"{page} was not built"


# --------------------------------------------------------------------------
# The scenario reference.


def _dataclass_of(annotation):
    """The dataclass a scenario field holds, directly, in a list or optional."""
    if dataclasses.is_dataclass(annotation):
        return annotation, ""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is list and dataclasses.is_dataclass(args[0]):
        return args[0], "[i]"
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        records = [a for a in args if dataclasses.is_dataclass(a)]
        if records:
            return records[0], ""
    return None, ""


def scenario_fields(schema, prefix: str = "") -> list:
    """(key, Field) for every key of a scenario file, depth first."""
    found = []
    for f in dataclasses.fields(schema):
        key = prefix + f.name
        found.append((key, f))
        record, index = _dataclass_of(f.type)
        if record is not None:
            found += scenario_fields(record, f"{key}{index}.")
    return found


def test_every_scenario_key_is_documented_in_its_field():
    from diagrams.scenario import Scenario

    fields = scenario_fields(Scenario)
    assert len(fields) > 60  # every section's keys, nested ones included
    undocumented = [key for key, f in fields if not f.metadata.get("doc")]
    assert undocumented == []


def test_every_scenario_key_is_in_the_reference_page(site):
    from diagrams.scenario import Scenario

    text = _text_of(site / "reference" / "scenario.html")
    keys = [key for key, _ in scenario_fields(Scenario)]
    assert "controller.lambda" in keys  # the YAML's key, not the attribute
    assert "workspace.obstacles[i].semi_axes" in keys
    assert [key for key in keys if key not in text] == []
    # Drake's own type links to Drake's documentation
    page = (site / "reference" / "scenario.html").read_text()
    assert "pydrake.systems.analysis.SimulatorConfig" in page


# --------------------------------------------------------------------------
# The output reference.


def json_keys(value, prefix: str = "") -> set:
    """Every key path of a JSON value: ``a.b``, ``a[].b`` inside lists."""
    keys = set()
    if isinstance(value, dict):
        for name, item in value.items():
            key = f"{prefix}.{name}" if prefix else name
            keys.add(key)
            keys |= json_keys(item, key)
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, (dict, list)):
                keys |= json_keys(item, f"{prefix}[]")
    return keys


SHIPPED = sorted((REPO / "models").glob("*.yaml"))
# Runs that add the keys that appear only on an exit from F or under cbf_qp.
EXTRA_RUNS = {
    "naive": ("paper_experiment.yaml", ["--controller", "naive", "--duration", "0.3"]),
    "cbf_qp": ("paper_experiment.yaml", ["--controller", "cbf_qp"]),
}


@pytest.fixture(scope="module")
def summaries(tmp_path_factory) -> dict:
    """summary.json of a short run of each shipped scenario and the extra runs."""
    from diagrams import run_scenario
    from diagrams.scenario import NavigationFunctionWarning

    runs = {path.stem: (path.name, []) for path in SHIPPED} | EXTRA_RUNS
    found = {}
    for name, (scenario, flags) in runs.items():
        out = tmp_path_factory.mktemp(name)
        if "--duration" not in flags:
            flags = [*flags, "--duration", "0.05"]
        arguments = [
            "--scenario",
            str(REPO / "models" / scenario),
            "--output",
            str(out),
        ]
        with warnings.catch_warnings():
            # paper_arm_shapes' spurious minima are known (The whole robot
            # among shapes); the summary is what this test reads
            warnings.simplefilter("ignore", NavigationFunctionWarning)
            assert run_scenario.main([*arguments, *flags]) == 0
        found[name] = json.loads((out / "summary.json").read_text())
    return found


def test_every_shipped_scenario_runs_in_the_summary_walk(summaries):
    assert {path.stem for path in SHIPPED} <= set(summaries)
    assert summaries["naive"]["collided"] is True
    assert summaries["cbf_qp"]["qp"] is not None


def test_the_summary_reference_holds_the_summary_contract():
    from diagrams.output_keys import SUMMARY_KEYS as documented

    top = {key for key in documented if "." not in key and "[" not in key}
    assert top == SUMMARY_KEYS


def test_every_summary_key_of_each_run_is_in_the_reference(summaries, site):
    from diagrams.output_keys import SUMMARY_KEYS as documented

    text = _text_of(site / "reference" / "outputs.html")
    walked = set().union(*(json_keys(s) for s in summaries.values()))
    assert {"collision.cause", "qp.solves", "min_clearance_spheres[].frame"} <= walked
    # lists of numbers (positions, waypoints) are values, not keys
    walked = {key for key in walked if not key.endswith("[]")}
    assert sorted(walked - set(documented)) == []
    assert [key for key in walked if key not in text] == []


def test_every_output_table_key_is_in_the_reference(site):
    from diagrams import output_keys
    from diagrams.compare import DEFINITIONS

    text = _text_of(site / "reference" / "outputs.html")
    tables = (
        output_keys.SUMMARY_KEYS,
        output_keys.MONTE_CARLO_KEYS,
        output_keys.COMPARISON_KEYS,
        DEFINITIONS,
    )
    for table in tables:
        assert all(table.values())
        assert [key for key in table if key not in text] == []


# --------------------------------------------------------------------------
# The commands reference.


def commands() -> list[str]:
    """Every ``python -m diagrams.X`` script: the modules with a main()."""
    found = []
    for path in sorted((REPO / "diagrams").glob("*.py")):
        if re.search(r"^def main\(", path.read_text(), re.M):
            found.append(f"diagrams.{path.stem}")
    return found


def test_every_flag_of_every_command_is_in_the_reference(site):
    text = _text_of(site / "reference" / "commands.html")
    assert len(commands()) >= 10
    for module in commands():
        assert f"python -m {module}" in text
        parser = command_parser(module)
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{module} {action.option_strings}: no help"
            for flag in action.option_strings:
                assert flag in text, f"{module} {flag} is not in the reference"


# --------------------------------------------------------------------------
# The examples.

FENCE = re.compile(r"^( *)```(\w+)\n(.*?)^\1```", re.M | re.S)


def blocks(document: Path, language: str) -> list[str]:
    """The fenced blocks of one language, dedented by their fence's indent."""
    found = []
    for indent, lang, body in FENCE.findall(document.read_text()):
        if lang == language:
            found.append("".join(line[len(indent) :] for line in body.splitlines(True)))
    return found


PYTHON_BLOCKS = [
    pytest.param(block, id=f"{doc.relative_to(REPO)}:{i}")
    for doc in DOCUMENTS
    if doc != TUTORIAL  # run in order, with its files, by tests/test_tutorial.py
    for i, block in enumerate(blocks(doc, "python"))
]


def test_there_are_python_blocks_to_run():
    assert len(PYTHON_BLOCKS) >= 2


@pytest.mark.parametrize("block", PYTHON_BLOCKS)
def test_python_block_runs(block, tmp_path):
    # From the repository's root, as the pages say; a fresh interpreter each.
    run = subprocess.run(
        [sys.executable, "-c", block],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    assert run.stdout.strip()  # every block prints what it shows


COMMAND = re.compile(r"python3? -m (diagrams\.[a-z_]+)([^`\n]*)")


def shell_commands() -> list[tuple[str, str, str]]:
    """(document, module, arguments) of every ``python -m diagrams.X`` in a
    README or page: in shell blocks (continued lines joined) and in inline
    code, as tables and text give them."""
    found = []
    for doc in DOCUMENTS:
        text = doc.read_text().replace("\\\n", " ")
        for module, arguments in COMMAND.findall(text):
            found.append((str(doc.relative_to(REPO)), module, arguments))
    return found


def test_there_are_shell_commands_to_check():
    modules = {module for _, module, _ in shell_commands()}
    assert {"diagrams.paper_experiment", "diagrams.run_scenario"} <= modules


@pytest.fixture(scope="module")
def help_texts() -> dict:
    """``python -m X --help`` of every command the documents use."""
    texts = {}
    for module in sorted({module for _, module, _ in shell_commands()}):
        run = subprocess.run(
            [sys.executable, "-m", module, "--help"],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert run.returncode == 0, f"{module} --help: {run.stderr}"
        texts[module] = run.stdout
    return texts


def test_every_shell_command_has_the_flags_it_uses(help_texts):
    unknown = []
    for doc, module, arguments in shell_commands():
        assert module in commands(), f"{doc}: no command {module}"
        flags = re.findall(r"(?<![\w-])(--[a-z][\w-]*)", arguments)
        options = {
            flag
            for action in command_parser(module)._actions
            for flag in action.option_strings
        }
        for flag in flags:
            if flag not in options or flag not in help_texts[module]:
                unknown.append(f"{doc}: {module} {flag}")
    assert unknown == []


# --------------------------------------------------------------------------
# The figures.

IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")


def sections(text: str) -> list[str]:
    """A page cut at its headings."""
    return re.split(r"^#+ ", text, flags=re.M)


def test_every_figure_exists_and_its_section_names_its_command():
    shown = 0
    for page in PAGES:
        for section in sections(page.read_text()):
            for figure in IMAGE.findall(section):
                shown += 1
                assert (page.parent / figure).is_file(), f"{page}: {figure}"
                assert COMMAND.search(section.replace("\\\n", " ")), (
                    f"{page.name}: the section showing {figure} names no command"
                )
    assert shown >= 20


# --------------------------------------------------------------------------
# The API reference.

SYSTEM_BLOCK = re.compile(
    r"\.\. pydrake_system::\n\n((?:[ ]+.*\n|\n)+?)\n*[ ]*(?:\S|\"\"\")"
)


def system_blocks() -> list[dict]:
    """The ``.. pydrake_system::`` blocks of the systems' docstrings, read
    with Drake's YAML loader."""
    from pydrake.common.yaml import yaml_load

    found = []
    for path in sorted((REPO / "systems").glob("*.py")):
        for body in SYSTEM_BLOCK.findall(path.read_text()):
            found.append(yaml_load(data=textwrap.dedent(body)))
    return found


def test_every_system_block_is_rendered_with_its_ports(site):
    blocks_found = system_blocks()
    assert len(blocks_found) >= 3
    text = _text_of(site / "reference" / "api_systems.html")
    assert "pydrake_system" not in text  # rendered, not shown as source
    for block in blocks_found:
        diagram = [line for line in text.splitlines() if block["name"] in line]
        assert diagram, f"{block['name']} has no block diagram"
        for port in [*block.get("input_ports", []), *block.get("output_ports", [])]:
            assert f"--> {port}" in text or f"{port} -->" in text


def test_every_public_class_and_function_is_in_the_api_reference(site):
    import importlib
    import inspect

    pages = _text_of(site / "reference" / "api_systems.html") + _text_of(
        site / "reference" / "api_diagrams.html"
    )
    missing = []
    for package in ("systems", "diagrams"):
        for path in sorted((REPO / package).glob("*.py")):
            if path.stem == "__init__":
                continue
            module = importlib.import_module(f"{package}.{path.stem}")
            for name, value in vars(module).items():
                public = not name.startswith("_") and getattr(value, "__doc__", None)
                mine = getattr(value, "__module__", None) == module.__name__
                if public and mine and inspect.isfunction(value):
                    if f"{name}(" not in pages:
                        missing.append(f"{module.__name__}.{name}")
    assert missing == []


def documented(key: str, table: dict) -> bool:
    """Whether a walked key matches a documented one, ``*`` standing for a
    name (a law, a scenario)."""
    for pattern in table:
        regex = re.escape(pattern).replace(r"\*", r"[^.\[\]]+")
        if re.fullmatch(regex, key):
            return True
    return False


def test_every_key_of_a_monte_carlo_run_is_in_the_reference(tmp_path, site):
    from diagrams import monte_carlo
    from diagrams.output_keys import MONTE_CARLO_KEYS, SUMMARY_KEYS

    arguments = ["--scenario", str(REPO / "models" / "paper_experiment.yaml")]
    arguments += ["--samples", "2", "--workers", "1", "--duration", "0.3"]
    assert monte_carlo.main([*arguments, "--output", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "monte_carlo.json").read_text())
    walked = {key for key in json_keys(result) if not key.endswith("[]")}
    # the scenario is the scenario file's keys (their own reference)
    walked = {key for key in walked if not key.startswith("scenario.")}
    assert "samples[].proposed.time_to_converge" in walked
    missing = []
    for key in sorted(walked):
        law_entry = re.fullmatch(r"samples\[\]\.[^.]+\.(.+)", key)
        if law_entry and law_entry.group(1) in SUMMARY_KEYS:
            continue  # the run's summary.json
        if not documented(key, MONTE_CARLO_KEYS):
            missing.append(key)
    assert missing == []
    text = _text_of(site / "reference" / "outputs.html")
    assert all(key in text for key in MONTE_CARLO_KEYS)


def test_every_key_of_a_comparison_is_in_the_reference(tmp_path, site):
    from diagrams import compare
    from diagrams.output_keys import COMPARISON_KEYS, COMPARISON_RUN_KEYS

    arguments = ["--scenario", str(REPO / "models" / "paper_experiment.yaml")]
    arguments += ["--duration", "0.05", "--samples", "1", "--alphas", "10"]
    assert compare.main([*arguments, "--workers", "1", "--output", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "comparison.json").read_text())
    walked = {key for key in json_keys(result) if not key.endswith("[]")}
    assert "scenarios.paper_experiment.monte_carlo.totals.naive.runs" in walked
    run_metrics = set(compare.DEFINITIONS) | set(COMPARISON_RUN_KEYS)
    missing = []
    for key in sorted(walked):
        if ".scenario." in key or key.startswith("definitions."):
            continue  # the scenario file's keys; the metrics' own names
        run = re.fullmatch(
            r"scenarios\.[^.]+\.(runs\.[^.]+|[^.]+\.starts\[\]\.[^.]+)\.(.+)", key
        )
        if run:
            if run.group(2).split(".")[0] not in run_metrics:
                missing.append(key)
        elif not documented(key, COMPARISON_KEYS):
            missing.append(key)
    assert missing == []
    text = _text_of(site / "reference" / "outputs.html")
    assert all(key in text for key in [*COMPARISON_KEYS, *COMPARISON_RUN_KEYS])
