"""The ``.. pydrake_system::`` directive of Drake's docstrings.

A LeafSystem's docstring lists its ports in a YAML block::

    .. pydrake_system::

        name: Adder
        input_ports: [u0, u1]
        output_ports: [sum]

Drake's own documentation renders it as a block diagram; stock Sphinx does
not know the directive. This one renders the same block diagram as text:
the system's name in a box, its inputs on the left, its outputs on the
right.
"""

from docutils import nodes
from docutils.parsers.rst import Directive
from sphinx.errors import ExtensionError


def block_diagram(name: str, inputs: list[str], outputs: list[str]) -> str:
    """The system as a text block diagram, inputs left, outputs right."""
    rows = max(len(inputs), len(outputs), 1)
    width = max(len(name), 8) + 4
    left = max((len(p) for p in inputs), default=0)
    lines = [" " * (left + 5) + "+" + "-" * width + "+"]
    for i in range(rows):
        label = name if i == 0 else ""
        port_in = inputs[i] if i < len(inputs) else ""
        arrow_in = " -->" if port_in else "    "
        port_out = outputs[i] if i < len(outputs) else ""
        arrow_out = "--> " + port_out if port_out else ""
        lines.append(
            f"{port_in:>{left}}{arrow_in} |  {label:<{width - 2}}|{arrow_out}".rstrip()
        )
    lines.append(" " * (left + 5) + "+" + "-" * width + "+")
    return "\n".join(lines)


def _ports(entries) -> list[str]:
    """Port names; Drake allows ``name (annotation)`` entries too."""
    return [str(e) for e in (entries or [])]


class PydrakeSystem(Directive):
    has_content = True

    def run(self):
        from pydrake.common.yaml import yaml_load

        text = "\n".join(self.content)
        try:
            data = yaml_load(data=text) or {}
        except Exception as error:
            raise ExtensionError(f"pydrake_system: not valid YAML: {error}") from None
        name = data.get("name")
        if not name:
            raise self.error("pydrake_system: the block needs a name")
        inputs = _ports(data.get("input_ports"))
        outputs = _ports(data.get("output_ports"))
        diagram = block_diagram(str(name), inputs, outputs)
        block = nodes.literal_block(diagram, diagram)
        block["classes"].append("pydrake-system")
        return [block]


def setup(app):
    app.add_directive("pydrake_system", PydrakeSystem)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
