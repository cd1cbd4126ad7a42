"""Study files: a base scenario, axes (grid values or random distributions) and a run count.

::

    name: threshold_tuning
    scenario: paper_dlc_85kmh.yaml     # base scenario, relative to this file
    runs: 2000                         # total runs (--runs overrides)
    seed: 7                            # axis draws and sensor noise (default: the scenario's seed)
    batch_size: 500                    # runs simulated at once (memory vs speed)
    axes:
      speed: [70 km/h, 85 km/h]                          # grid
      fault.sensor: {choice: [none, yaw_rate], weights: [1, 1]}
      fault.magnitude: {yaw_rate: {choice: [2 deg/s, 5 deg/s]}}   # per faulty sensor
      fault.start: {uniform: [2 s, 7 s]}
    tune: {false_alarm_rate: 0.1 /h, detect_within: 100 ms}

Expansion (tested): the grid is the Cartesian product of the grid axes in
file order, the last axis varying fastest; run ``i`` takes grid point
``i mod G`` (so any first ``k`` runs cover the grid evenly and ``--runs k``
gives exactly the first ``k`` runs of the full study).  Random axis ``a`` of
run ``i`` is drawn from ``default_rng(SeedSequence(seed, spawn_key=(i,
crc32(a))))`` and the run's sensor noise from ``SeedSequence(seed,
spawn_key=(i,))`` (what ``simulate`` gives run ``i``), or, with a ``seed``
axis, from ``SeedSequence(value).spawn(1)[0]`` (what ``simulate(sc.replace(seed=
value), 1)`` gives).  A run's values depend only on the study and ``i``.
"""
from __future__ import annotations

import copy
import json
import zlib
from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import ConfigError, DiagbenchError
from diagbench.core.schema import Field
from diagbench.studies.axes import Axis

__all__ = ["Study", "RunSpec", "STUDY_KEYS", "AXIS_NAMES", "FIXED_AXES", "TUNE_FIELDS"]

STUDY_KEYS = ("name", "description", "scenario", "base", "runs", "seed", "batch_size", "axes", "tune")
#: axis names (``<x>`` = a maneuver parameter, sensor or vehicle parameter)
AXIS_NAMES = ("speed", "duration", "maneuver", "maneuver.<parameter>", "poles.<sensor>", "thresholds.<sensor>",
              "fault.sensor", "fault.kind", "fault.magnitude", "fault.start", "fault.end", "vehicle.<parameter>",
              "seed")
#: the axis names given whole (the others are ``maneuver.<parameter>``, ``poles.<sensor>``,
#: ``thresholds.<sensor>`` and ``vehicle.<parameter>``)
FIXED_AXES = ("speed", "duration", "maneuver", "fault.sensor", "fault.kind", "fault.magnitude", "fault.start",
          "fault.end", "seed")
TUNE_FIELDS = {
    "false_alarm_rate": Field("frequency", default=0.1 / 3600, positive=True,
                              doc="target false alarms per unit time of fault-free driving (0.1 /h)"),
    "confidence": Field("dimensionless", default=0.95, minimum=0.5, maximum=0.9999,
                        doc="Clopper-Pearson confidence level"),
    "detect_within": Field("time", default=0.1, positive=True, doc="detection deadline after the fault start"),
    "detection_probability": Field("dimensionless", default=0.95, minimum=0.01, maximum=1.0,
                                   doc="probability that defines the minimal detectable fault"),
    "horizon": Field("time", default=2.0, positive=True, maximum=60.0,
                     doc="time after a fault start kept per run for the detection curves"),
}
_DESIGN = ("speed", "duration", "maneuver")


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines run ``index`` of a study (SI values).

    Parameters
    ----------
    index : int
        Run number (0-based).
    design : dict
        Values that shape the simulation and the observer design (``speed``,
        ``duration``, ``maneuver``, ``maneuver.*``, ``poles.*``); runs with
        equal designs share one plant simulation and one observer bank.
    vehicle : tuple of (str, float)
        Relative deviations of plant parameters (observers keep the nominal vehicle).
    fault : dict or None
        ``{sensor, kind, start, end, magnitude}`` or None (fault-free).
    thresholds : dict
        Sensor -> threshold.
    noise_seed : int or None
        ``seed`` axis value, None = the study seed with spawn key ``(index,)``.
    span : tuple or None
        A study on logs (:mod:`~diagbench.studies.logbase`): ``(piece, first step, end step)`` on the
        ECU grid of the diagnosed piece: a fault-free window, or a faulty run's fault start to the
        end of its piece.
    """

    index: int
    design: dict
    vehicle: tuple
    fault: dict | None
    thresholds: dict
    noise_seed: int | None = None
    span: tuple | None = None

    @property
    def design_key(self) -> str:
        """Canonical text of :attr:`design` (runs with one key share a plant and a bank)."""
        return json.dumps(self.design, sort_keys=True, default=str)

    def rng(self, study_seed: int) -> np.random.Generator:
        """The run's sensor-noise generator.

        Parameters
        ----------
        study_seed : int

        Returns
        -------
        numpy.random.Generator
        """
        if self.noise_seed is not None:
            return np.random.default_rng(np.random.SeedSequence(self.noise_seed, spawn_key=(0,)))
        return np.random.default_rng(np.random.SeedSequence(study_seed, spawn_key=(self.index,)))


@dataclass
class Study:
    """A validated study.

    Parameters
    ----------
    name : str
    base : Scenario
        The base scenario.
    axes : dict name -> Axis or dict sensor -> Axis
        Parsed axes in file order (``fault.magnitude`` may be per faulty sensor).
    runs : int
        Number of runs.
    seed : int
    batch_size : int
    tune : dict
        :data:`TUNE_FIELDS` values (SI).
    source : str
        The study file (for messages).
    raw : dict
        The mapping as read (for the resume manifest).
    description : str
    """

    name: str
    base: object
    axes: dict
    runs: int
    seed: int
    batch_size: int
    tune: dict
    source: str = "study"
    raw: dict = field(default_factory=dict, repr=False)
    description: str = ""
    _designs: dict = field(default_factory=dict, repr=False, init=False)
    _base_key: str = field(default="", repr=False, init=False)

    @property
    def grid_axes(self) -> list:
        """The grid axes in file order."""
        return [a for a in self.axes.values() if isinstance(a, Axis) and a.is_grid]

    @property
    def grid_size(self) -> int:
        """Number of grid points (1 without grid axes)."""
        return int(np.prod([len(a.values) for a in self.grid_axes], dtype=np.int64)) if self.grid_axes else 1

    def cache_key(self, spec: RunSpec) -> str:
        """Key of a run's plant and observer design across studies: the base scenario, its vehicle and the design.

        Parameters
        ----------
        spec : RunSpec

        Returns
        -------
        str
        """
        if not self._base_key:
            import hashlib

            text = json.dumps({"base": self.base.raw, "vehicle": self.base.vehicle.to_dict(),
                               "dir": str(self.base.base_dir)}, sort_keys=True, default=str)
            self._base_key = hashlib.sha256(text.encode()).hexdigest()
        return self._base_key + spec.design_key

    def with_runs(self, n: int) -> "Study":
        """The same study with ``n`` runs (``--runs``); the first ``n`` runs are unchanged.

        Parameters
        ----------
        n : int

        Returns
        -------
        Study

        Raises
        ------
        ConfigError
            ``n < 1``.
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"--runs: expected an integer >= 1, got {n!r}")
        new = copy.copy(self)
        new.runs = n + self.fault_free_windows
        return new

    @property
    def on_logs(self) -> bool:
        """True when the base is measured logs (:class:`~diagbench.studies.logbase.LogBase`)."""
        return bool(getattr(self.base, "is_logs", False))

    @property
    def fault_free_windows(self) -> int:
        """On logs: the fault-free runs cut from the logs (runs ``0 .. W-1``); 0 for a scenario."""
        return len(self.base.windows()) if self.on_logs else 0

    def manifest(self) -> dict:
        """What a sweep folder must match to be resumed: the study, its base scenario and the run count.

        Returns
        -------
        dict
        """
        raw = copy.deepcopy(self.raw)
        raw.pop("runs", None)
        raw.pop("batch_size", None)  # the results do not depend on it
        raw["tune"] = {"horizon": self.tune["horizon"]}  # the only tune value the sweep uses
        out = {"format": 1, "study": raw, "runs": self.runs, "base_scenario": self.base.raw,
               "vehicle": self.base.vehicle.to_dict()}
        if self.base.diagnosis.method == "robust":  # its parts hold scores (|r| - floor) / std, not |r|
            out["reduced"] = "scores"
        return out

    def run(self, i: int) -> RunSpec:
        """Run ``i`` (expansion rules in the module docstring).

        Parameters
        ----------
        i : int
            0 <= i < :attr:`runs`.

        Returns
        -------
        RunSpec

        Raises
        ------
        ConfigError
            A drawn value that is invalid (a bad unit, a fault after the end of the run).
        """
        if self.on_logs:
            return self._log_run(i)
        out = self._draw(i, i % self.grid_size)
        base_fault = self.base.faults[0].to_dict() if self.base.faults else None
        return self._spec(i, out, base_fault)

    def _draw(self, i: int, g: int) -> dict:
        """Run ``i``'s axis values at grid point ``g`` (SI)."""
        vals = {}
        for a in reversed(self.grid_axes):  # mixed radix, last axis fastest
            g, k = divmod(g, len(a.values))
            vals[a.name] = k
        out = {}

        def value(name, dim):
            spec = self.axes[name]
            if isinstance(spec, dict):  # per faulty sensor
                sensor = out.get("fault.sensor")
                if sensor not in spec:
                    raise ConfigError(f"{self.source}.axes.{name}: no entry for faulty sensor {sensor!r} "
                                      f"(have {sorted(spec)})")
                spec = spec[sensor]
            if spec.is_grid:
                return spec.grid_value(vals[name], dim)
            rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i, zlib.crc32(name.encode()))))
            return spec.draw(rng, dim)

        base_fault = self.base.faults[0].to_dict() if self.base.faults else None
        names = list(self.axes)
        order = [n for n in ("fault.sensor", "fault.kind") if n in self.axes] + \
                [n for n in names if n not in ("fault.sensor", "fault.kind")]
        for name in order:
            if name.startswith("fault.") and name != "fault.sensor" and "fault.sensor" in out \
                    and out["fault.sensor"] is None:
                continue  # a fault-free run: no other fault value is drawn
            out[name] = value(name, self._dimension(name, out, base_fault))
        return out

    def _log_run(self, i: int) -> RunSpec:
        """Run ``i`` of a study on logs (:mod:`~diagbench.studies.logbase`): a fault-free window or a faulty run."""
        base, W = self.base, self.fault_free_windows
        thresholds = dict(base.diagnosis.thresholds)
        if i < W:
            k, p, a, b = base.windows()[i]
            design = {"log": k, "piece": p, "duration": base.pieces[p][1].size / base.diagnosis.ecu_rate}
            return RunSpec(i, design, (), None, thresholds, None, (p, a, b))
        j = i - W
        out = self._draw(i, j % self.grid_size)
        log = (j // self.grid_size) % len(base.paths)
        ranges = base.fault_steps(log, self.tune["horizon"])
        if not ranges:
            raise ConfigError(f"{self.source}.base.logs: {base.paths[log].name} has no diagnosed piece longer than "
                              f"settle + tune.horizon ({base.settle:g} s + {self.tune['horizon']:g} s): no room for "
                              "a fault and its detection")
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i, zlib.crc32(b"fault.start"))))
        u = int(rng.integers(sum(b - a for _, a, b in ranges)))
        for p, a, b in ranges:
            if u < b - a:
                break
            u -= b - a
        step = a + u
        design = {"log": log, "piece": p, "duration": base.pieces[p][1].size / base.diagnosis.ecu_rate}
        design.update({k: v for k, v in out.items() if k.startswith("poles.")})
        thresholds.update({k.split(".", 1)[1]: float(v) for k, v in out.items() if k.startswith("thresholds.")})
        fault = {"kind": "bias", "end": None, "magnitude": None, **{k.split(".", 1)[1]: v for k, v in out.items()
                                                                   if k.startswith("fault.")}}
        fault["start"] = float(base.pieces[p][1][step])
        return RunSpec(i, design, (), fault, thresholds, out.get("seed"), (p, step, base.pieces[p][1].size))

    def _dimension(self, name, out, base_fault):
        from diagbench.simulation.faults import FAULT_KINDS, SENSOR_DIMENSIONS

        head, _, tail = name.partition(".")
        if name in ("speed",):
            return "speed"
        if name in ("duration", "fault.start", "fault.end"):
            return "time"
        if head == "thresholds":
            return SENSOR_DIMENSIONS[tail]
        if head == "vehicle":
            return "dimensionless"
        if name == "fault.magnitude":
            sensor = out.get("fault.sensor", (base_fault or {}).get("sensor"))
            kind = out.get("fault.kind", (base_fault or {}).get("kind", "bias"))
            if sensor is None or kind not in FAULT_KINDS:
                return "dimensionless"
            return FAULT_KINDS[kind].magnitude_dimension(sensor)
        return None

    def _spec(self, i, out, base_fault) -> RunSpec:
        design = {k: v for k, v in out.items() if k in _DESIGN or k.startswith(("maneuver.", "poles."))}
        vehicle = tuple((k.split(".", 1)[1], float(v)) for k, v in out.items() if k.startswith("vehicle."))
        thresholds = dict(self.base.diagnosis.thresholds)
        thresholds.update({k.split(".", 1)[1]: float(v) for k, v in out.items() if k.startswith("thresholds.")})
        fault = None
        fault_axes = {k.split(".", 1)[1]: v for k, v in out.items() if k.startswith("fault.")}
        if self._fault_axes():
            fault = {**(base_fault or {"kind": "bias", "end": None, "magnitude": None}), **fault_axes}
            if fault.get("sensor") is None:
                fault = None
            elif fault.get("start") is None:
                raise ConfigError(f"{self.source}.axes: the faults need a start: give a fault.start axis "
                                  "(the base scenario has no fault)")
        return RunSpec(i, design, vehicle, fault, thresholds, out.get("seed"))

    def design_scenario(self, spec: RunSpec):
        """The fault-free scenario of a run's design (cached per design key).

        Parameters
        ----------
        spec : RunSpec

        Returns
        -------
        Scenario

        Raises
        ------
        ConfigError
            The design values give an invalid scenario (the message names the axis values).
        """
        key = spec.design_key
        if key not in self._designs:
            from diagbench.simulation.scenario import scenario_from_dict

            data = copy.deepcopy(self.base.raw)
            d = spec.design
            if "maneuver" in d:
                if not isinstance(d["maneuver"], dict):
                    raise ConfigError(f"{self.source}.axes.maneuver: expected maneuver mappings (kind and its "
                                      f"parameters), got {d['maneuver']!r}")
                m = dict(d["maneuver"])
                m.setdefault("speed", data["maneuver"].get("speed"))
                data["maneuver"] = m
            for k, v in d.items():
                if k.startswith("maneuver."):
                    data["maneuver"][k.split(".", 1)[1]] = v
                elif k.startswith("poles."):
                    diag = data.setdefault("diagnosis", {}) or {}
                    data["diagnosis"] = diag
                    diag["poles"] = {**(diag.get("poles") or {}), k.split(".", 1)[1]: v}
            if "speed" in d:
                data["maneuver"]["speed"] = d["speed"]
            if "duration" in d:
                data["duration"] = d["duration"]
            data["faults"] = []
            data.pop("sensors", None)  # already in the base's vehicle
            where = f"{self.source}: axes {', '.join(f'{k}={_short(v)}' for k, v in d.items())}: scenario"
            try:
                self._designs[key] = scenario_from_dict(data, where, self.base.base_dir, vehicle=self.base.vehicle)
            except DiagbenchError as err:
                raise ConfigError(str(err)) from None
        return self._designs[key]

    def fault_of(self, spec: RunSpec, duration: float) -> list:
        """The run's faults as Fault objects (empty when fault-free).

        Parameters
        ----------
        spec : RunSpec
        duration : float
            The run length [s] (a fault must start before it).

        Returns
        -------
        list of Fault

        Raises
        ------
        ConfigError
            An invalid fault, or one that starts after the end of the run.
        """
        from diagbench.simulation.faults import fault_from_config

        if not self._fault_axes():
            return list(self.base.faults)
        if spec.fault is None:
            return []
        f = fault_from_config(spec.fault, f"{self.source}.axes.fault (run {spec.index})")
        if f.start >= duration:
            raise ConfigError(f"{self.source}.axes.fault.start: run {spec.index} starts a fault at {f.start:g} s, "
                              f"after the end of the run ({duration:g} s)")
        return [f]

    def _fault_axes(self) -> bool:
        return any(k.startswith("fault.") for k in self.axes)

    def check(self, progress=None) -> dict:
        """Expand every run and build every design, fault and plant vehicle (no simulation).

        Parameters
        ----------
        progress : callable, optional
            Unused hook, reserved.

        Returns
        -------
        dict
            Design key -> the design's fault-free scenario (:meth:`design_scenario`), in the order of
            their first runs.

        Raises
        ------
        ConfigError
            The first run whose values are invalid.
        """
        from diagbench.studies.plant import plant_vehicle

        seen, designs = set(), {}
        if self.on_logs:  # no scenario: the runs' faults, on their logs
            for i in range(self.runs):
                spec = self.run(i)
                designs.setdefault(spec.design_key, self.base)
                self.fault_of(spec, float(self.base.pieces[spec.design["piece"]][1][-1]) + 1.0)
            return designs
        for i in range(self.runs):
            spec = self.run(i)
            sc = self.design_scenario(spec)
            designs.setdefault(spec.design_key, sc)
            self.fault_of(spec, sc.duration)
            if spec.vehicle and spec.vehicle not in seen:
                seen.add(spec.vehicle)
                plant_vehicle(sc.vehicle, spec.vehicle, f"{self.source}.axes (run {i})")
        return designs


def _short(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v if not isinstance(v, dict) else json.dumps(v, sort_keys=True)
