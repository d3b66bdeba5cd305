"""Reads the project's docstrings as they are written: Google style with
plain-text formulas, not reStructuredText.

The docstrings are written for ``help()`` and an editor: formulas and tables
are indented under the sentence that introduces them, and |x| is a norm. As
reStructuredText, an indented block is a block quote and |x| a substitution.
Before napoleon reads a docstring, this hook turns each indented block of its
running text into a literal block (kept as written, in a fixed font) and
escapes ``|`` outside inline literals. Napoleon's sections (``Args:``, ...)
and directives (``.. pydrake_system::``) are left to napoleon and Sphinx.
"""

import re

SECTION = re.compile(
    r"^(Args|Arguments|Parameters|Keyword Args|Other Parameters|Returns|Return|"
    r"Raises|Yields|Attributes|Example|Examples|Note|Notes|Warning|Warnings|"
    r"See Also|References|Methods|Todo):\s*$"
)
BULLET = re.compile(r"^([-*+]|\d+[.)]|\(\w+\)) ")


def _escape_bars(line: str) -> str:
    parts = re.split(r"(``.*?``)", line)
    return "".join(p if p.startswith("``") else p.replace("|", "\\|") for p in parts)


def plain_text(lines: list[str]) -> list[str]:
    """The docstring's lines with indented running text made literal."""
    out = []
    mode = "text"  # "text", "section", "directive", "literal"
    previous = ""  # the last non-blank line at indent 0
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if stripped and indent == 0:
            if mode == "literal":
                out.append("")
            mode = "text"
            if SECTION.match(line):
                mode = "section"
            elif stripped.startswith(".. "):
                mode = "directive"
            previous = line
            out.append(_escape_bars(line) if mode == "text" else line)
            continue
        if mode == "text" and stripped and previous and not BULLET.match(previous):
            if out and out[-1].strip():
                out.append("")
            out.append("::")
            out.append("")
            mode = "literal"
        if mode in ("literal", "directive") or not stripped:
            out.append(line)
        else:
            out.append(_escape_bars(line))
    return out


def _process(app, what, name, obj, options, lines):
    lines[:] = plain_text(lines)


def setup(app):
    # before napoleon (priority 500), which reads the sections
    app.connect("autodoc-process-docstring", _process, priority=400)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
