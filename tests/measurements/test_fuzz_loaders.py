"""Property-based fuzzing of every loader of user input (issue 7).

Generated scenario, vehicle and mapping structures (valid files mutated at random
places: values replaced by NaN, huge or negative numbers, wrong types, random
unicode, quantities with random units; keys deleted, added, misspelt), raw YAML
texts (shipped files with characters cut, inserted or swapped) and CSV / VBOX logs
(random headers, units, delimiters, decimal marks, NaN, garbage cells, truncated,
repeated rows and repeated time stamps, time steps in unit-less milliseconds) go to:

* ``diagbench.simulation.scenario.scenario_from_dict`` and ``diagbench.simulation.scenario.load_scenario``
* ``vehicle_models.params.load_vehicle``
* ``diagbench.measurements.mapping.mapping_from_dict`` and ``read_mapping_file``
* ``diagbench.measurements.load_measurement`` (also on folders of per-channel ``.npy`` arrays)

The property: a loader either returns, or raises one of the project's own
:class:`~diagbench.core.errors.DiagbenchError` types whose message is one non-empty
line that names where the problem is (the file, the ``where`` prefix, the
argument, or at least a ``subject: `` prefix).  Any other exception fails the
test, with hypothesis' shrunk input.

Profiles (``HYPOTHESIS_PROFILE``):

* ``ci`` (default): 300 examples per test (about 2,100 cases in all), derandomized
  so every run tries the same cases; the file runs in well under a minute.
* ``thorough``: 2,000 examples per test, 14,000 cases (18,000 loader calls) in all (at least 10,000,
  checked by the last test, which checks at least 1,500 in ``ci``), random seeds; the tests are then marked ``slow``::

      HYPOTHESIS_PROFILE=thorough pytest tests/measurements/test_fuzz_loaders.py -p no:cacheprovider

  (about 1 minute on a 2-core machine; add ``--hypothesis-seed=N`` to repeat a run).
"""
from __future__ import annotations

import copy
import os
import re
import tempfile
from pathlib import Path

import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from diagbench.core.errors import ArgumentError, DiagbenchError  # noqa: E402
from diagbench.simulation.faults import FAULT_KEYS, FAULT_KINDS  # noqa: E402
from diagbench.simulation.maneuvers import MANEUVERS  # noqa: E402
from diagbench.measurements import load_measurement  # noqa: E402
from diagbench.measurements.mapping import CANONICAL, mapping_from_dict, read_mapping_file  # noqa: E402
from diagbench.simulation.scenario import SCENARIO_KEYS, load_scenario, scenario_from_dict  # noqa: E402
from vehicle_models.params import VEHICLE_FIELDS, load_vehicle, shipped_vehicles  # noqa: E402
from tests.paths import DATA, ROOT


_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much])
settings.register_profile("ci", max_examples=300, derandomize=True, **_COMMON)
settings.register_profile("thorough", max_examples=2000, **_COMMON)
PROFILE_NAME = os.environ.get("HYPOTHESIS_PROFILE", "ci")
PROFILE = settings.get_profile(PROFILE_NAME)
THOROUGH = PROFILE_NAME == "thorough"
pytestmark = [pytest.mark.slow] if THOROUGH else []

#: test name -> number of generated cases run (checked by the last test in the thorough profile)
COUNTS: dict[str, int] = {}


# ----------------------------------------------------------------------------- the property
def check(call, *names: str, counter: str):
    """Run ``call()``; a DiagbenchError must be one non-empty line naming one of ``names``."""
    COUNTS[counter] = COUNTS.get(counter, 0) + 1
    try:
        return call()
    except DiagbenchError as err:
        msg = str(err)
        assert msg.strip(), f"empty message from {type(err).__name__}"
        assert len(msg.splitlines()) == 1, f"message is not one line: {msg!r}"
        named = [n for n in names if n and n in msg] or re.findall(r"^[^\s:][^:]*: \S", msg)
        if isinstance(err, ArgumentError):
            named.append(err.argument)
        assert named, f"message names neither one of {names} nor a 'subject: ' prefix: {msg!r}"
        return None


@pytest.fixture(scope="module")
def work():
    """A folder for the generated files (module scope: hypothesis reuses it between examples)."""
    with tempfile.TemporaryDirectory(prefix="fuzz_") as d:
        d = Path(d)
        (d / "log.csv").write_text((DATA / "canonical.csv").read_text())
        yield d


# ----------------------------------------------------------------------------- value strategies
UNITS = ["m", "mm", "cm", "km", "kg", "t", "s", "ms", "min", "h", "Hz", "kHz", "rad", "mrad", "deg", "°", "N",
         "kN", "g", "mph", "kph", "%", "1", "km/h", "m/s", "m/s^2", "m/s²", "deg/s", "rad/s", "rad/s^2", "kg m^2",
         "kg*m^2", "N/rad", "N/deg", "N m/rad", "N m s/rad", "rad/rad", "deg/deg", "rad/N", "1/s", "s^-1",
         "m^2/s^3", "(m/s^2)^2/Hz", "g/sqrt(Hz)", "furlong", "deg/s/s", "m/s/", "/s", "^2", "m^", "m^-", "m^1e9",
         "m^99999999999", "kg^0.5", "m**2", "hhmmss"]

numbers = st.one_of(
    st.integers(-10**4, 10**4),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.sampled_from([0, -0.0, 1, -1, 1e308, -1e308, 5e-324, 2**63, -2**64, 10**400, float("nan"), float("inf"),
                     -float("inf")]),
)
number_text = st.one_of(numbers.map(str), st.sampled_from(["1e999", "-1e999", "nan", "NaN", "inf", ".5", "5.",
                                                            "1_000", "0x1F", "1,5", "--3", "+-1", "", "1e", "e5"]))
quantities = st.builds(lambda x, sep, u: f"{x}{sep}{u}", number_text, st.sampled_from(["", " ", "  ", "\t"]),
                       st.sampled_from(UNITS) | st.text(max_size=6))
scalars = st.one_of(st.none(), st.booleans(), numbers, quantities, quantities, st.text(max_size=12),
                    st.sampled_from(["", " ", "\n", "~", "null", "yes", "\u2028", "\x85", "é", "🚗"]),
                    st.dates(), st.datetimes())
keys = st.one_of(st.text(max_size=10), st.integers(-5, 5), st.booleans(), st.none(), st.floats(allow_nan=False))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(keys, inner, max_size=4), max_leaves=8)


def _typo(key):
    """Strategy: a misspelling of ``key`` (a dropped, doubled or swapped character, or its case)."""
    k = str(key)
    if len(k) < 2:
        return st.just(k + "_")
    return st.integers(0, len(k) - 2).flatmap(lambda i: st.sampled_from([
        k[:i] + k[i + 1:], k[:i] + k[i] + k[i:], k[:i] + k[i + 1] + k[i] + k[i + 2:], k.upper(), k + " "]))


def _containers(node, out):
    if isinstance(node, dict):
        out.append(node)
        for v in node.values():
            _containers(v, out)
    elif isinstance(node, list):
        out.append(node)
        for v in node:
            _containers(v, out)
    return out


@st.composite
def mutated(draw, base, known_keys, extra=st.nothing()):
    """``base`` (a nested dict) with 1-4 random edits at random places.

    Edits: replace a value (by a random value, a quantity or ``extra``), delete a key or
    item, add a known or random key, misspell a key, wrap a value in a list.
    """
    d = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        node = draw(st.sampled_from(_containers(d, [])))
        op = draw(st.sampled_from(["replace", "replace", "quantity", "extra", "delete", "add", "typo", "wrap"]))
        if isinstance(node, list):
            if not node or op == "add":
                node.append(draw(values | extra))
                continue
            i = draw(st.integers(0, len(node) - 1))
        else:
            if op == "add" or not node:
                node[draw(st.sampled_from(known_keys) | keys)] = draw(values | extra)
                continue
            i = draw(st.sampled_from(list(node)))
        if op == "replace":
            node[i] = draw(values)
        elif op == "quantity":
            node[i] = draw(quantities | numbers)
        elif op == "extra":
            node[i] = draw(extra | values)
        elif op == "delete":
            del node[i]
        elif op == "wrap":
            node[i] = [node[i]]
        elif op == "typo" and isinstance(node, dict):
            node[draw(_typo(i))] = node.pop(i)
    return d


def _yaml_text(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


@st.composite
def text_edits(draw, text: str):
    """``text`` with 1-3 character-level edits (cut, insert a YAML/CSV special, swap, truncate)."""
    specials = st.sampled_from(["&a ", "*a", "<<: *a\n", "\t", "\x00", "\ufeff", ":", "- ", "[", "{", "'", '"',
                                "\n", "\r\n", "#", "!!python/object:os.system ", "!!binary ", "%YAML 1.1\n", ";",
                                ",", "?", "|", ">", "\u2028", "é", "\x1b", "---\n", "...\n"])
    for _ in range(draw(st.integers(1, 3))):
        n = len(text)
        i = draw(st.integers(0, n))
        op = draw(st.sampled_from(["cut", "insert", "insert", "truncate", "dup_line"]))
        if op == "cut":
            text = text[:i] + text[i + draw(st.integers(1, 20)):]
        elif op == "insert":
            text = text[:i] + draw(specials | st.text(max_size=4)) + text[i:]
        elif op == "truncate":
            text = text[:i]
        else:
            lines = text.splitlines(keepends=True)
            if lines:
                j = draw(st.integers(0, len(lines) - 1))
                lines.insert(j, lines[j])
                text = "".join(lines)
    return text


# ----------------------------------------------------------------------------- scenarios
SCENARIO = yaml.safe_load((ROOT / "fault_scenarios" / "paper_yaw_rate_fault.yaml").read_text())
SCENARIO_TEXTS = [p.read_text() for p in sorted((ROOT / "fault_scenarios").glob("*.yaml"))]
MANEUVER_KEYS = sorted({k for c in MANEUVERS.values() for k in c.FIELDS} | {"kind"})
KNOWN_SCENARIO_KEYS = sorted(set(SCENARIO_KEYS) | set(MANEUVER_KEYS) | set(FAULT_KEYS) | {
    "ecu_rate", "thresholds", "poles", "persistence", "evaluator", "ay", "yaw_rate", "roll_rate", "rate", "model",
    "noise_std", "bias", "resolution", "range", "delay", "preview_time", "min_preview", "anticipation"})


def _maneuver(kind):
    fields = MANEUVERS[kind].FIELDS
    return st.fixed_dictionaries({"kind": st.just(kind)},
                                 optional={k: quantities | numbers | scalars for k in fields}
                                 | ({"file": st.sampled_from(["log.csv", "nope.csv", "", "."]) | st.text(max_size=8)}
                                    if "file" in fields else {}))


maneuvers = st.sampled_from(sorted(MANEUVERS)).flatmap(_maneuver)
faults = st.lists(st.fixed_dictionaries({}, optional={
    "sensor": st.sampled_from(["ay", "yaw_rate", "roll_rate", "yawrate", ""]) | scalars,
    "kind": st.sampled_from(sorted(FAULT_KINDS)) | scalars,
    "start": quantities | numbers, "end": quantities | numbers | st.none(),
    "magnitude": quantities | numbers}), max_size=3)
diagnosis = st.fixed_dictionaries({}, optional={
    "ecu_rate": quantities | numbers, "persistence": numbers | scalars,
    "evaluator": st.sampled_from(["threshold", "cusum", "x"]) | scalars,
    "thresholds": st.dictionaries(st.sampled_from(["ay", "yaw_rate", "roll_rate", "y"]), quantities | numbers),
    "poles": st.dictionaries(st.sampled_from(["ay", "yaw_rate", "roll_rate"]),
                             st.lists(numbers | quantities | st.just("1+2j"), max_size=5) | scalars)})


# ----------------------------------------------------------------------------- found by fuzzing
# What the fuzzer found in the other modules is fixed, each with a test at the end of this file:
# K1 an unhashable maneuver `kind` (TypeError), K2 an unbounded speed / run_up (MemoryError in
# np.arange), K3-K6 a user's text with line breaks or control characters echoed raw into a message
# (fault sensor/kind, a unit, a replay file name, a vehicle path): every DiagbenchError message is now
# one line (diagbench.core.errors.one_line).  The generators filter nothing.


@st.composite
def scenarios(draw):
    d = copy.deepcopy(SCENARIO)
    if draw(st.booleans()):
        d["maneuver"] = draw(maneuvers)
    if draw(st.booleans()):
        d["faults"] = draw(faults)
    if draw(st.booleans()):
        d["diagnosis"] = draw(diagnosis)
    d["vehicle"] = draw(st.sampled_from(["sedan", "suv", "sedan", "car.yaml"]))
    return draw(mutated(d, KNOWN_SCENARIO_KEYS, maneuvers | faults | diagnosis))


@settings(PROFILE)
@given(data=scenarios())
def test_fuzz_scenario_from_dict(work, data):
    check(lambda: scenario_from_dict(data, "fuzz_scenario", base_dir=work), "fuzz_scenario", "sedan", "suv",
          "car.yaml", str(work), counter="scenario_from_dict")


@settings(PROFILE)
@given(text=st.one_of(scenarios().map(_yaml_text), st.sampled_from(SCENARIO_TEXTS).flatmap(text_edits),
                      st.text(max_size=200)))
def test_fuzz_load_scenario(work, text):
    path = work / "scenario.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    check(lambda: load_scenario(path), str(path), "sedan", "suv", "car.yaml", str(work), counter="load_scenario")


# ----------------------------------------------------------------------------- vehicles
VEHICLE = yaml.safe_load(shipped_vehicles()["sedan"].read_text())
VEHICLE_TEXTS = [p.read_text() for p in shipped_vehicles().values()]
KNOWN_VEHICLE_KEYS = sorted(set(VEHICLE_FIELDS) | set(VEHICLE) | {"effects", "compliance", "range", "ratio"}
                            | set(VEHICLE["tyres"]) | set(VEHICLE["steering"]) | set(VEHICLE["sensors"]["ay"]))


@settings(PROFILE)
@given(text=st.one_of(mutated(VEHICLE, KNOWN_VEHICLE_KEYS).map(_yaml_text),
                      st.sampled_from(VEHICLE_TEXTS).flatmap(text_edits)))
def test_fuzz_load_vehicle(work, text):
    path = work / "car.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    check(lambda: load_vehicle(path), str(path), counter="load_vehicle")


# ----------------------------------------------------------------------------- mappings
MAPPINGS = [yaml.safe_load((DATA / "logger_mapping.yaml").read_text()),
            yaml.safe_load((ROOT / "examples" / "mappings" / "vbox.yaml").read_text())]
KNOWN_MAPPING_KEYS = sorted(set(CANONICAL) | {"format", "time", "columns", "steering_ratio", "check_units",
                                               "delimiter", "decimal", "column", "unit", "sign", "scale",
                                               "offset"})
column_specs = st.one_of(st.text(max_size=8), st.fixed_dictionaries({}, optional={
    "column": st.sampled_from(list(CANONICAL) + ["VehSpd", "YawRate"]) | scalars,
    "unit": st.sampled_from(UNITS) | scalars, "sign": st.sampled_from([1, -1, 0, 2, -1.0]) | scalars,
    "scale": numbers | scalars, "offset": numbers | quantities}))
mappings = st.one_of(
    st.sampled_from(MAPPINGS).flatmap(lambda m: mutated(m, KNOWN_MAPPING_KEYS, column_specs)),
    st.fixed_dictionaries({}, optional={
        "format": st.sampled_from(["csv", "vbo", "mdf", "mat", "CSV", "xls"]) | scalars,
        "time": column_specs, "columns": st.dictionaries(st.sampled_from(list(CANONICAL)) | keys, column_specs,
                                                         max_size=6),
        "steering_ratio": numbers | quantities, "check_units": scalars,
        "delimiter": st.sampled_from([",", ";", "\t", "", ",,", " "]) | scalars,
        "decimal": st.sampled_from([".", ",", ";"]) | scalars}),
)


@settings(PROFILE)
@given(data=mappings)
def test_fuzz_mapping_from_dict(data):
    check(lambda: mapping_from_dict(data, "fuzz_mapping"), "fuzz_mapping", counter="mapping_from_dict")


@settings(PROFILE)
@given(text=st.one_of(mappings.map(_yaml_text), st.sampled_from(
    [(DATA / "logger_mapping.yaml").read_text(), (ROOT / "examples" / "mappings" / "vbox.yaml").read_text()]
).flatmap(text_edits)))
def test_fuzz_read_mapping_file(work, text):
    path = work / "mapping.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    check(lambda: read_mapping_file(path), str(path), counter="read_mapping_file")


# ----------------------------------------------------------------------------- measurements
CELLS = st.one_of(number_text, st.sampled_from(["", " ", "nan", "NaN", "-", "n/a", "1e400", "-1e400", "1,5", '"3"',
                                                "0x10", "inf", "ÿ", "\x00"]), st.text(max_size=4))
HEADER_NAMES = list(CANONICAL) + ["Timestamp", "VehSpd", "SWA", "LatAccel", "YawRate", "RollRate", "x", ""]


@st.composite
def csv_logs(draw):
    """A CSV log: header with units, uniform time base, numbers from a seeded sine, then random damage."""
    import numpy as np

    names = draw(st.lists(st.sampled_from(HEADER_NAMES) | st.text(max_size=6), min_size=1, max_size=8)
                 | st.just(["time", "speed", "steer", "ay", "yaw_rate", "roll_rate"]))
    units = [draw(st.none() | st.sampled_from(UNITS) | st.text(max_size=4)) for _ in names]
    style = draw(st.sampled_from(["[{}]", "({})", "[{}", "{} ]"]))
    header = [n if u is None else f"{n} {style.format(u)}" for n, u in zip(names, units)]
    delim = draw(st.sampled_from([",", ";", "\t"]))
    n = draw(st.sampled_from([0, 1, 2, 3, 50, 150, 250]))
    dt = draw(st.sampled_from([0.01, 0.02, 0.1, 1.0, 0.0, -0.02, 1e-9, 1e9, 10.0, 20.0]))  # 10, 20: ms unit-less
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    t = np.arange(n) * dt
    table = [[repr(float(x)) for x in row] for row in
             np.column_stack([t] + [rng.normal(0, 10 ** rng.uniform(-3, 3), n) for _ in names[1:]])]
    for _ in range(draw(st.integers(0, 6))):  # damage: cells, truncated rows, dropped rows
        if not table:
            break
        i = draw(st.integers(0, len(table) - 1))
        op = draw(st.sampled_from(["cell", "cell", "truncate", "extra", "drop", "time", "dup_row", "same_time"]))
        if not table[i] and op in ("cell", "time"):
            op = "extra"
        if op == "cell":
            table[i][draw(st.integers(0, len(table[i]) - 1))] = draw(CELLS)
        elif op == "truncate":
            table[i] = table[i][:draw(st.integers(0, len(names) - 1))]
        elif op == "extra":
            table[i].append(draw(CELLS))
        elif op == "drop":
            del table[i]
        elif op == "dup_row":  # a logger export repeats a row whole
            table.insert(i + 1, list(table[i]))
        elif op == "same_time":  # a row with the time stamp of the one before, other values
            table.insert(i + 1, [table[i][0]] + [draw(CELLS) for _ in table[i][1:]])
        else:
            table[i][0] = draw(number_text)
    lines = [delim.join(header)] + [delim.join(r) for r in table]
    if draw(st.booleans()):
        lines.insert(0, "# " + draw(st.text(max_size=10)).replace("\n", " "))
    text = "\n".join(lines) + draw(st.sampled_from(["\n", "", "\n\n", "\r\n"]))
    if draw(st.integers(0, 4)) == 0:
        text = text[:draw(st.integers(0, len(text)))]
    return text


@st.composite
def measurements(draw):
    """(file name, text, mapping, options) for ``load_measurement``."""
    kind = draw(st.sampled_from(["csv", "csv", "logger", "vbo"]))
    if kind == "csv":
        name, text = "log.csv", draw(csv_logs())
        mapping = draw(st.none() | st.none() | mappings)
    elif kind == "logger":
        name, text = "logger.csv", draw(text_edits((DATA / "logger.csv").read_text()))
        mapping = draw(st.just(MAPPINGS[0]) | mutated(MAPPINGS[0], KNOWN_MAPPING_KEYS, column_specs))
    else:
        name, text = "run.vbo", draw(text_edits((DATA / "run.vbo").read_text()))
        mapping = draw(st.just(MAPPINGS[1]) | mutated(MAPPINGS[1], KNOWN_MAPPING_KEYS, column_specs))
    options = draw(st.fixed_dictionaries({}, optional={
        "start": st.none() | numbers, "end": st.none() | numbers, "min_segment": numbers,
        "held": st.sampled_from(["reconstruct", "keep", "x"]), "vehicle": st.sampled_from(["sedan", None]),
        "check_units": st.none() | st.booleans()}))
    return name, text, mapping, options


@settings(PROFILE)
@given(case=measurements())
def test_fuzz_load_measurement(work, case):
    name, text, mapping, options = case
    path = work / name
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    where = mapping_from_dict.__defaults__[0]  # a dict mapping is reported as "mapping"
    check(lambda: load_measurement(path, mapping, **options), str(path), where, "sedan",
          counter="load_measurement")


@settings(PROFILE)
@given(text=st.one_of(st.text(max_size=300), st.binary(max_size=300).map(lambda b: b.decode("latin-1"))))
def test_fuzz_yaml_text_any_loader(work, text):
    """Arbitrary text as a scenario, vehicle and mapping file: never anything but a ConfigError."""
    path = work / "any.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    check(lambda: load_scenario(path), str(path), "sedan", "suv", str(work), counter="any_yaml")
    check(lambda: load_vehicle(path), str(path), counter="any_yaml")
    check(lambda: read_mapping_file(path), str(path), counter="any_yaml")


# ----------------------------------------------------------------------------- issue 17: what hardening II found
# H1 an exact duplicate row, or a repeated time stamp, cut the log there and dropped the rest (exit 0);
# H2 a time column in ms without a unit loaded as seconds (a 100 Hz log as 0.1 Hz); H3 a key given twice
# in a YAML mapping kept the last value.  Properties, on generated cases:
KEY_LINE = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*):( |$)")
YAML_TEXTS = SCENARIO_TEXTS + VEHICLE_TEXTS + [(DATA / "logger_mapping.yaml").read_text(),
                                               (ROOT / "examples" / "mappings" / "vbox.yaml").read_text()]


def _block_keys(text: str) -> list:
    """(line index, key) of the block-style keys of a YAML text (from its composed nodes)."""
    out, lines = [], text.splitlines()

    def walk(node):
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                i = k.start_mark.line
                if isinstance(k, yaml.ScalarNode) and not node.flow_style and i < len(lines):
                    m = KEY_LINE.match(lines[i])
                    one_line = v.start_mark.line == i and v.end_mark.line == i and not (
                        isinstance(v, yaml.ScalarNode) and v.style in ("|", ">"))
                    below = v.start_mark.line > i and not isinstance(v, yaml.ScalarNode)
                    if m and m.group(2) == k.value and len(m.group(1)) == k.start_mark.column and (one_line or below):
                        out.append((i, k.value, below))
                walk(v)
        elif isinstance(node, yaml.SequenceNode):
            for v in node.value:
                walk(v)

    walk(yaml.compose(text, Loader=yaml.SafeLoader))
    return out


@st.composite
def twice_keyed(draw):
    """(text, line, key): a valid YAML file with one of its block keys given again on the next line."""
    text = draw(st.sampled_from(YAML_TEXTS) | mappings.map(_yaml_text) | scenarios().map(_yaml_text))
    keyed = _block_keys(text)
    if not keyed:
        text = YAML_TEXTS[0]
        keyed = _block_keys(text)
    i, key, opens_block = draw(st.sampled_from(keyed))
    lines = text.splitlines()
    indent = KEY_LINE.match(lines[i]).group(1)
    value = "" if opens_block else " " + draw(st.sampled_from(["1", "x", "[]", "{}", "2 s", "~"]))
    return "\n".join(lines[:i + 1] + [f"{indent}{key}:{value}"] + lines[i + 1:]) + "\n", i + 2, key


@settings(PROFILE)
@given(case=twice_keyed())
def test_fuzz_key_given_twice_is_refused_by_every_loader(work, case):
    """H3: whatever the file and the key, every YAML loader refuses it, naming the file, the line and the key."""
    text, line, key = case
    path = work / "twice.yaml"
    path.write_text(text, encoding="utf-8")
    COUNTS["key_twice"] = COUNTS.get("key_twice", 0) + 1
    for load in (load_scenario, load_vehicle, read_mapping_file):
        with pytest.raises(DiagbenchError) as info:
            load(path)
        assert str(info.value).startswith(f"{path}: line {line}: key '{key}' is given twice in the same mapping"), (
            str(info.value), text)


CANON_LINES = (DATA / "canonical.csv").read_text().splitlines()  # a comment, the header, 201 rows at 50 Hz


@settings(PROFILE)
@given(dups=st.lists(st.integers(0, 200), max_size=6), same=st.lists(st.integers(0, 200), max_size=6),
       seed=st.integers(0, 2**16))
def test_fuzz_repeated_rows_keep_the_whole_log(work, dups, same, seed):
    """H1: exact duplicate rows and repeated time stamps (other values) anywhere: the log loads whole, as
    without them (the first row of each time stamp kept), and the counts are reported."""
    import numpy as np

    rng = np.random.default_rng(seed)
    head, body = CANON_LINES[:2], [[ln] for ln in CANON_LINES[2:]]
    for i in dups:
        body[i].append(body[i][0])
    for i in same:
        cells = body[i][0].split(",")
        cells[1 + rng.integers(len(cells) - 1)] = repr(float(rng.normal()))
        body[i].append(",".join(cells))
    path = work / "repeated.csv"
    path.write_text("\n".join(head + [ln for b in body for ln in b]) + "\n")
    COUNTS["repeated_rows"] = COUNTS.get("repeated_rows", 0) + 1
    m, ref = load_measurement(path), load_measurement(DATA / "canonical.csv")
    np.testing.assert_array_equal(m.time, ref.time)
    for k, v in ref.signals.items():
        np.testing.assert_array_equal(m.signals[k], v)
    assert m.quality.repeated == {"duplicate_rows": len(dups), "repeated_times": len(same)}


@settings(PROFILE, max_examples=max(PROFILE.max_examples // 6, 20))  # each case simulates a log
@given(fs=st.sampled_from([20.0, 50.0, 100.0, 200.0, 250.0, 500.0]), duration=st.floats(5.0, 60.0),
       seed=st.integers(0, 2**16), how=st.sampled_from(["none", "header", "mapping"]))
def test_fuzz_unitless_ms_time_is_refused(work, fs, duration, seed, how):
    """H2: a log at 20-500 Hz with its time in ms: refused without a unit, read right with one."""
    import numpy as np
    from scipy.signal import butter, sosfiltfilt

    from diagbench.core.errors import DataError

    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * fs)) / fs
    d = sosfiltfilt(butter(2, min(1.0, 0.4 * fs / 2), fs=fs, output="sos"), rng.standard_normal(t.size))
    steer = 0.03 * d / np.max(np.abs(d))
    v = 20.0 + 0.01 * rng.standard_normal(t.size)
    r = v * steer / 2.8
    cols = {"time": t * 1000.0, "speed": v, "steer": steer, "ay": v * r, "yaw_rate": r, "roll_rate": 0.1 * r}
    header = ["time [ms]" if how == "header" else "time"] + list(cols)[1:]
    path = work / "ms.csv"
    path.write_text("\n".join([",".join(header)] + [",".join(f"{x:.6g}" for x in row) for row in zip(*cols.values())])
                    + "\n")
    COUNTS["ms_time"] = COUNTS.get("ms_time", 0) + 1
    if how == "none":
        with pytest.raises(DataError, match=r"\(time\) has no unit and time looks like milliseconds: give the unit "
                                            r"in the header \(`time \[ms\]`\) or the mapping"):
            load_measurement(path)
    else:
        m = load_measurement(path, {"time": {"column": "time", "unit": "ms"}} if how == "mapping" else None)
        assert m.quality.median_dt == pytest.approx(1.0 / fs, rel=1e-3)


@st.composite
def npy_folders(draw):
    """{name: (values, time base)} of arrays as a folder of per-channel .npy files holds them, then damage."""
    import numpy as np

    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    out = {}
    for name in draw(st.lists(st.sampled_from(["speed", "swa", "imu", "gyro", "x"]), min_size=1, max_size=4,
                              unique=True)):
        n = draw(st.sampled_from([0, 1, 2, 5, 50, 400]))
        rate = draw(st.sampled_from([10.0, 89.0, 104.0, 200.0, 1e-3, 1e6]))
        t = draw(st.sampled_from([0.0, 46408.5, -5.0, 1e12])) + np.cumsum(
            np.full(n, 1.0 / rate) * rng.uniform(0.7, 1.3, n))
        shape = draw(st.sampled_from([(n,), (n, 1), (n, 3), (n, 2, 2), (n + 1,), (max(n - 1, 0), 3), ()]))
        x = rng.normal(0, 10 ** rng.uniform(-3, 3), shape) if shape else np.float64(1.0)
        op = draw(st.sampled_from(["none", "none", "nan_t", "nan_x", "back", "same", "int", "bool", "t2d", "gap"]))
        if n and op == "nan_t":
            t[draw(st.integers(0, n - 1))] = np.nan
        elif op == "nan_x" and np.size(x) and np.ndim(x):
            x.flat[draw(st.integers(0, x.size - 1))] = np.nan
        elif n > 2 and op == "back":
            t[n // 2] = t[0]
        elif n > 2 and op == "same":
            t[n // 2] = t[n // 2 - 1]
        elif op == "int":
            x = np.asarray(np.round(x), dtype=np.int16)
        elif op == "bool":
            x = np.asarray(x) > 0
        elif op == "t2d":
            t = t[:, None]
        elif n > 4 and op == "gap":
            t[n // 2:] += 50.0 / rate
        out[name] = (x, t)
    return out


@settings(PROFILE, max_examples=max(PROFILE.max_examples // 3, 20))
@given(folder=npy_folders(), mapping=st.none() | st.fixed_dictionaries({"columns": st.fixed_dictionaries({}, optional={
    k: st.sampled_from(["speed", "swa", "imu.x", "imu.1", "gyro.z", "x", "nope"]) for k in
    ("speed", "steering_wheel", "ay", "yaw_rate", "roll_rate")})}, optional={"steering_ratio": st.just(15)}))
def test_fuzz_npy_folder(work, folder, mapping):
    """A folder of per-channel arrays with any shapes, rates, NaN, time going back, gaps: loads or one line."""
    import numpy as np

    d = work / "npy"
    if d.exists():
        for p in d.iterdir():
            p.unlink()
    d.mkdir(exist_ok=True)
    for name, (x, t) in folder.items():
        np.save(d / f"{name}.npy", x)
        np.save(d / f"{name}_t.npy", t)
    where = mapping_from_dict.__defaults__[0]
    check(lambda: load_measurement(d, mapping, vehicle="sedan"), str(d), where, counter="npy_folder")

    def every_channel():  # the grid of all channels, whatever the mapping names
        from diagbench.measurements.mapping import ColumnMapping
        from diagbench.measurements.binary_formats import read_npy_dir

        table = read_npy_dir(d, ColumnMapping())
        got = table.load(list(table.columns))
        t = got["time"]
        assert t.ndim == 1 and t.size >= 2 and np.all(np.diff(t) > 0), t
        assert all(np.shape(v) == t.shape for v in got.values())
        assert any(n.startswith("grid: ") for n in table.notes)

    check(every_channel, str(d), counter="npy_folder")


# ----------------------------------------------------------------------------- known issues, pinned
def _base_scenario(**maneuver):
    d = copy.deepcopy(SCENARIO)
    d["maneuver"].update(maneuver)
    return d


def test_fixed_k1_unhashable_maneuver_kind():
    with pytest.raises(DiagbenchError, match="unknown maneuver kind"):
        scenario_from_dict(_base_scenario(kind=[]), "k1")


def test_fixed_k2_huge_lane_change_speed():
    with pytest.raises(DiagbenchError, match="speed"):
        scenario_from_dict(_base_scenario(speed=1e12), "k2")


def test_fixed_k3_fault_sensor_line_break():
    d = copy.deepcopy(SCENARIO)
    d["faults"][0]["sensor"] = "yaw\nrate"
    check(lambda: scenario_from_dict(d, "k3"), "k3", counter="known")


def test_fixed_k4_duration_unit_line_break():
    d = copy.deepcopy(SCENARIO)
    d["duration"] = "8 s\u2028x"
    check(lambda: scenario_from_dict(d, "k4"), "k4", counter="known")


def test_fixed_k5_replay_file_control_character(work):
    d = copy.deepcopy(SCENARIO)
    d["maneuver"] = {"kind": "replay", "file": "a\x0cb.csv"}
    check(lambda: scenario_from_dict(d, "k5", base_dir=work), "k5", counter="known")


def test_fixed_k6_vehicle_path_control_character(work):
    d = copy.deepcopy(SCENARIO)
    d["vehicle"] = "\r"
    check(lambda: scenario_from_dict(d, "k6", base_dir=work), "k6", counter="known")


def test_the_fuzzers_ran_the_profiles_number_of_cases():
    """The tests above ran the generated cases their profile promises: at least 10,000 in all in the
    thorough profile, at least 1,500 in the ci profile (300 examples per test, fewer where hypothesis
    exhausts a small strategy).  Skipped only when some of the fuzzers were deselected (``-k``)."""
    fuzzed = {k: n for k, n in COUNTS.items() if k != "known"}
    if len(fuzzed) < 11:
        pytest.skip(f"only {len(fuzzed)} of the 11 fuzzers ran in this session (deselected)")
    print(fuzzed)
    assert sum(fuzzed.values()) >= (10_000 if THOROUGH else 1_500), fuzzed
