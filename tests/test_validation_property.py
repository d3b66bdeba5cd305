"""Property: loading a randomly mutated scenario succeeds or raises ScenarioError."""

import copy
import os
import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_dump, yaml_load

from diagrams.scenario import ScenarioError, load_scenario
from tests.conftest import PAPER_SCENARIO

BASE = yaml_load(filename=str(PAPER_SCENARIO))

SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.sampled_from([10**400, -(10**400)]),
    st.booleans(),
    st.none(),
    st.text(max_size=8),
    st.sampled_from(
        ["nearest", "proposed", "naive", "clockwise", "joint", "1e3", "-0"]
    ),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.text(max_size=5), SCALARS, max_size=3),
)


def leaf_paths(node, prefix=()):
    """Every key path in the nested data, containers included."""
    paths = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        paths.append(prefix + (key,))
        if isinstance(value, (dict, list)):
            paths.extend(leaf_paths(value, prefix + (key,)))
    return paths


PATHS = leaf_paths(BASE)


@st.composite
def mutations(draw):
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        path = draw(st.sampled_from(PATHS))
        node = data
        try:
            for key in path[:-1]:
                node = node[key]
            action = draw(st.sampled_from(["replace", "delete", "add"]))
            if action == "replace":
                node[path[-1]] = draw(VALUES)
            elif action == "delete" and isinstance(node, dict):
                del node[path[-1]]
            elif isinstance(node, dict):
                node[draw(st.text(min_size=1, max_size=6))] = draw(VALUES)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed or replaced this path
    return data


# The suite's run is derandomized, so it is the same on every machine and
# every run; NAVTRACK_PROPERTY_EXAMPLES=N explores N random examples instead.
EXPLORE = os.environ.get("NAVTRACK_PROPERTY_EXAMPLES")


@settings(
    max_examples=int(EXPLORE or 60),
    derandomize=EXPLORE is None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=mutations())
def test_mutated_scenario_loads_or_raises_scenario_error(tmp_path, data):
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml_dump(data))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            load_scenario(path)
        except ScenarioError as error:
            message = str(error)
            assert message and "\n" not in message and "Traceback" not in message
