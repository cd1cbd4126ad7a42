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
from diagbench.studies.logbase import check_log_axis, read_log_base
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
    check_keys(data, STUDY_KEYS, where)
    if not isinstance(data.get("name"), str) or not data["name"]:
        raise ConfigError(f"{where}.name: missing required key (a string)")
    base = _read_base(data, where, base_dir)
    on_logs = getattr(base, "is_logs", False)
    seed = data.get("seed", 0 if on_logs else base.seed)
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
        if on_logs:
            check_log_axis(name, at)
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
    if on_logs:
        _check_log_faults(axes, where)
    tune = read_mapping(data.get("tune"), TUNE_FIELDS, f"{where}.tune")
    study = Study(name=data["name"], base=base, axes=axes, runs=0, seed=seed,
                  batch_size=data.get("batch_size", 500), tune=tune, source=where, raw=copy.deepcopy(data),
                  description=str(data.get("description") or ""))
    study.runs = (data.get("runs") or study.grid_size * (len(base.paths) if on_logs else 1)) \
        + study.fault_free_windows
    if on_logs and not study.fault_free_windows:
        raise ConfigError(f"{where}.base.logs: no diagnosed time left after settle ({base.settle:g} s) in any log")
    return study


def _read_base(data: dict, where: str, base_dir):
    """The study's base: a scenario (``scenario:``) or measured logs (``base:``), exactly one of them."""
    from diagbench.simulation.scenario import load_scenario

    if ("scenario" in data) == ("base" in data):
        raise ConfigError(f"{where}: give exactly one of 'scenario' (a base scenario file) and 'base' "
                          f"(fault-free logs: {{logs: [...], vehicle: ...}}), got "
                          f"{'both' if 'scenario' in data else 'neither'}")
    if "base" in data:
        return read_log_base(data["base"], f"{where}.base", base_dir)
    if not isinstance(data.get("scenario"), str) or not data["scenario"]:
        raise ConfigError(f"{where}.scenario: missing required key (a string)")
    path = Path(data["scenario"])
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(f"{where}.scenario: base scenario '{data['scenario']}' not found (looked for {path})")
    return load_scenario(path)


def _check_log_faults(axes: dict, where: str) -> None:
    """On logs every faulty run needs a sensor; the fault-free runs are the logs themselves."""
    a = axes.get("fault.sensor")
    if a is None:
        raise ConfigError(f"{where}.axes: a study on logs needs a fault.sensor axis (the sensors faults are "
                          "injected on; the fault-free runs are the logs themselves)")
    if "none" in [str(v) for v in a.values] or None in a.values:
        raise ConfigError(f"{where}.axes.fault.sensor: none is not a choice on logs: the fault-free runs are the "
                          "logs themselves (cut into base.window pieces); list only faulty sensors")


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
    if isinstance(data, dict) and not {"scenario", "base"} & set(data) and {"vehicle", "maneuver"} & set(data):
        raise ConfigError(f"{path} is a scenario file, not a study: use `diagbench run` / `diagbench check`, or "
                          "write a study file whose 'scenario:' names it (see fault_scenarios/study_*.yaml)")
    study = study_from_dict(data, str(path), base_dir=path.parent)
    return study.with_runs(runs) if runs is not None else study
