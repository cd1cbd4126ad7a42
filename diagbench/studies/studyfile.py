"""Reading study files strictly: keys, axis names, axis specs, the ``tune`` section.

Unknown keys and axis names are one-line errors naming the file and key, with
the closest valid name; every run is expanded at load time
(:meth:`~diagbench.studies.study.Study.check` at sweep time builds designs too).
"""
from __future__ import annotations

import copy
from pathlib import Path

from diagbench.core.errors import ConfigError, closest
from diagbench.core.schema import check_keys, load_yaml, read_mapping
from diagbench.core.signals import SENSORS
from diagbench.studies.axes import parse_axis_spec
from diagbench.studies.study import AXIS_NAMES, FIXED_AXES, STUDY_KEYS, TUNE_FIELDS, Study

__all__ = ["study_from_dict", "load_study"]


def _check_axis_name(name: str, where: str, vehicle) -> None:
    from vehicle_models.params import VEHICLE_FIELDS

    head, _, tail = str(name).partition(".")
    ok = name in FIXED_AXES or (head == "maneuver" and tail and tail != "kind") \
        or (head in ("poles", "thresholds") and tail in SENSORS) \
        or (head == "vehicle" and tail in VEHICLE_FIELDS and VEHICLE_FIELDS[tail].dimension not in (None,))
    if not ok:
        if head in ("poles", "thresholds"):
            raise ConfigError(f"{where}: unknown sensor '{tail}'{closest(tail, SENSORS)}; expected {list(SENSORS)}")
        if head == "vehicle":
            numeric = [k for k, f in VEHICLE_FIELDS.items() if f.dimension is not None]
            raise ConfigError(f"{where}: unknown vehicle parameter '{tail}'{closest(tail, numeric)}")
        if name == "maneuver.kind":
            raise ConfigError(f"{where}: to vary the maneuver kind, give whole maneuvers as a 'maneuver' axis")
        raise ConfigError(f"{where}: unknown axis '{name}'{closest(name, FIXED_AXES)}; expected one of {list(AXIS_NAMES)}")


def study_from_dict(data: dict, where: str = "study", base_dir: Path | None = None) -> Study:
    """Validate a study mapping.

    Parameters
    ----------
    data : dict
        As read from YAML.
    where : str
        The file, for messages.
    base_dir : Path, optional
        Folder the ``scenario`` path is relative to.

    Returns
    -------
    Study

    Raises
    ------
    ConfigError
        Unknown or missing keys, bad axes or values (one line naming the file and key).
    """
    from diagbench.simulation.scenario import load_scenario

    check_keys(data, STUDY_KEYS, where)
    for key in ("name", "scenario"):
        if not isinstance(data.get(key), str) or not data[key]:
            raise ConfigError(f"{where}.{key}: missing required key (a string)")
    path = Path(data["scenario"])
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(f"{where}.scenario: base scenario '{data['scenario']}' not found (looked for {path})")
    base = load_scenario(path)
    seed = data.get("seed", base.seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}.seed: expected a non-negative integer, got {seed!r}")
    for key, default in (("runs", None), ("batch_size", 500)):
        v = data.get(key, default)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ConfigError(f"{where}.{key}: expected an integer >= 1, got {v!r}")
    axes_cfg = data.get("axes") or {}
    check_keys(axes_cfg, axes_cfg, f"{where}.axes")  # a mapping
    axes = {}
    for name, spec in axes_cfg.items():
        at = f"{where}.axes.{name}"
        _check_axis_name(name, at, base.vehicle)
        if name == "fault.magnitude" and isinstance(spec, dict) and spec and set(spec) <= set(SENSORS):
            axes[name] = {s: parse_axis_spec(name, sub, f"{at}.{s}") for s, sub in spec.items()}
            for s, a in axes[name].items():
                if a.is_grid:
                    raise ConfigError(f"{at}.{s}: a per-sensor magnitude must be a distribution; "
                                      "for fixed values write {choice: [...]}")
            continue
        axes[name] = parse_axis_spec(name, spec, at)
    for name in ("fault.sensor",):
        a = axes.get(name)
        if a is not None:
            for v in a.values:
                if v != "none" and v not in SENSORS:
                    raise ConfigError(f"{where}.axes.{name}: unknown sensor {v!r}{closest(v, SENSORS)}; expected "
                                      f"none or one of {list(SENSORS)}")
    tune = read_mapping(data.get("tune"), TUNE_FIELDS, f"{where}.tune")
    study = Study(name=data["name"], base=base, axes=axes, runs=0, seed=seed,
                  batch_size=data.get("batch_size", 500), tune=tune, source=where, raw=copy.deepcopy(data),
                  description=str(data.get("description") or ""))
    study.runs = data.get("runs") or study.grid_size
    return study


def load_study(path, runs: int | None = None) -> Study:
    """Load and validate a study YAML file.

    Parameters
    ----------
    path : str or Path
    runs : int, optional
        Override the file's run count (``--runs``).

    Returns
    -------
    Study

    Raises
    ------
    ConfigError
        For a missing file, bad YAML, unknown keys or bad values, or a scenario file.
    """
    path = Path(path)
    data = load_yaml(path, "study file")
    if isinstance(data, dict) and "scenario" not in data and {"vehicle", "maneuver"} & set(data):
        raise ConfigError(f"{path} is a scenario file, not a study: use `diagbench run` / `diagbench check`, or "
                          "write a study file whose 'scenario:' names it (see fault_scenarios/study_*.yaml)")
    study = study_from_dict(data, str(path), base_dir=path.parent)
    return study.with_runs(runs) if runs is not None else study
