"""Random scenario and datagen YAML: every text loads and validates, or is refused with a
station error whose message is one line (never another exception, never a crash).

Texts are built from the schemas' own keys with values of random types at random depths, and
some are then broken (characters cut, swapped or inserted) so the YAML itself is malformed.
"""

import dataclasses
import os
import subprocess
import sys

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from station.datagen.config import DatagenConfig, load_datagen_config
from station.errors import StationError
from station.scenario import (
    CameraSpec,
    MeshObject,
    ModelFileObject,
    ProceduralObject,
    Scenario,
    load_scenario_text,
)


def _schema_keys(schema, seen=None) -> set[str]:
    """Every field name in a (Drake or dataclass) schema and the schemas inside it."""
    seen = set() if seen is None else seen
    if schema in seen:
        return set()
    seen.add(schema)
    keys = set()
    try:
        instance = schema()
    except TypeError:
        return keys
    if dataclasses.is_dataclass(schema):
        fields = dataclasses.fields(schema)
    else:
        fields = getattr(schema, "__fields__", ())
    for f in fields:
        keys.add(f.name)
        value = getattr(instance, f.name, None)
        if dataclasses.is_dataclass(value) or hasattr(type(value), "__fields__"):
            keys |= _schema_keys(type(value), seen)
    return keys


SCHEMAS = (Scenario, DatagenConfig, CameraSpec, ProceduralObject, MeshObject, ModelFileObject)
KEYS = sorted(set().union(*(_schema_keys(s) for s in SCHEMAS)))
TAGS = ["!ProceduralObject", "!MeshObject", "!ModelFileObject", "!Rpy", "!Nope", ""]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["mug", "cuboid", "sap", "point", "robotiq_2f85", ".nan", "-.inf", "[1"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=7),
        st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=6), inner, max_size=5),
    ),
    max_leaves=25,
)
documents = st.dictionaries(st.sampled_from(KEYS), values, max_size=6)


@st.composite
def yaml_texts(draw) -> str:
    """A YAML document of schema keys and random values, maybe with a tag, maybe broken."""
    text = yaml.safe_dump(draw(documents), default_flow_style=draw(st.booleans()))
    tag = draw(st.sampled_from(TAGS))
    if tag and draw(st.booleans()):  # a tagged entry in a list, as objects are written
        key = draw(st.sampled_from(["objects", "cameras", "clutter"]))
        text += f"{key}: [{tag} {{{draw(st.sampled_from(KEYS))}: 1}}]\n"
    if draw(st.integers(0, 3)) == 0:  # malformed: cut, insert or swap characters
        n = len(text)
        i, j = sorted(draw(st.tuples(st.integers(0, n), st.integers(0, n))))
        junk = draw(st.text(alphabet=":{}[]-!&*|>'\"#%@`\t\n ", max_size=4))
        text = text[:i] + junk + text[j:]
    return text


def _loads_or_one_line_error(load, text: str) -> None:
    try:
        load(text)
    except StationError as e:
        message = str(e)
        assert message and "\n" not in message, repr(message)


FUZZ = settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", 150)),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@FUZZ
@given(yaml_texts())
def test_random_scenario_yaml_loads_or_gives_one_line(text):
    _loads_or_one_line_error(load_scenario_text, text)


@FUZZ
@given(yaml_texts())
def test_random_datagen_yaml_loads_or_gives_one_line(text):
    _loads_or_one_line_error(lambda t: load_datagen_config(text=t), text)


@settings(max_examples=3, deadline=None, database=None)
@given(yaml_texts())
def test_cli_scene_with_random_yaml_runs_or_exits_2_in_one_line(tmp_path_factory, text):
    """``pickstation scene`` on a random scenario file (short horizons forced on top)."""
    tmp = tmp_path_factory.mktemp("fuzz")
    indented = "".join(f"  {line}\n" for line in text.splitlines())
    (tmp / "s.yaml").write_text(f"fuzz:\n{indented}")
    tiny = "{clutter: {settle_time: 0.05}, simulation_duration: 0.05, cameras: []}"
    args = ["--scenario-file", "s.yaml", "--scenario-name", "fuzz", "--scenario-text", tiny]
    proc = subprocess.run(
        [sys.executable, "-m", "station.cli", "scene", *args, "--out", "out", "--quiet"],
        capture_output=True,
        text=True,
        cwd=tmp,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
        timeout=300,
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    if proc.returncode == 0:
        assert (tmp / "out" / "poses.json").is_file()
    else:
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert lines[0].startswith("pickstation: error: ")
        assert not (tmp / "out").exists()
