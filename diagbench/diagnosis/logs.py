"""The diagnosis (observer bank, residuals, decision) on *measured* logs: the library of ``diagbench diagnose``.

The logs load as for ``compare`` (:func:`diagbench.measurements.logs.load_logs`: each
log on its own; ``--data`` repeatable, ``--mapping``, ``--start``/``--end``, gaps, held
channels, units); the measured steer is the road-wheel angle.  Each gap-free piece of a log
(:attr:`~diagbench.measurements.inputs.ModelInputs.segments`) is put on the ECU grid
(``diagnosis.ecu_rate``; linear interpolation when the log has another rate) and
diagnosed on its own: the observers restart after a gap.  Faults (``--faults``, a YAML
list in the scenario's ``faults:`` format, times in seconds of log time) are injected
onto the logged signals in SI; the files are never modified.  One observer bank,
designed over the speeds every log reaches, runs through
:func:`diagbench.diagnosis.methods.run_diagnosis`, the same call as ``run``; ``--method robust``
selects the robust method there.  The command: :mod:`diagbench.cli.diagnose`; outputs:
:mod:`diagbench.reporting.diagnose`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS

__all__ = ["diagnose", "read_faults_file", "read_diagnosis_file", "check_faults", "diagnose_inputs", "SegmentDiagnosis",
           "LogDiagnosis", "SETTLE", "ecu_pieces", "settled"]

#: seconds without decisions after each (re)start of the observers (``--settle``): restarted mid-manoeuvre
#: on examples/track_log.csv, the calibrated sedan's observers cross a threshold for up to 0.39 s
SETTLE = 0.5


# ------------------------------------------------------------------ input files
def read_faults_file(path) -> list:
    """The faults of a ``--faults`` file: a YAML list in the scenario's ``faults:`` format (or a scenario).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of Fault
        SI values; times in seconds of log time (since the file's first sample).

    Raises
    ------
    ConfigError
        Missing file, bad YAML, not a list, or a bad entry (named ``FILE[i].key``).
    """
    from diagbench.simulation.faults import parse_faults
    from diagbench.core.schema import load_yaml

    data = load_yaml(path, "faults file", allow_list=True)
    where = str(path)
    if isinstance(data, dict) and "faults" in data:
        data, where = data["faults"], f"{path}: faults"
    if not isinstance(data, list):
        got = "an empty file" if data in (None, {}) else type(data).__name__
        raise ConfigError(f"{where}: expected a list of faults (the scenario's faults: format, e.g. "
                          f"'- {{sensor: yaw_rate, kind: bias, start: 20 s, magnitude: 5 deg/s}}'), got {got}")
    return parse_faults(data, where)


def read_diagnosis_file(path=None, method=None):
    """The diagnosis settings of ``diagnose``: defaults, a ``--diagnosis`` file, then ``--method``.

    Parameters
    ----------
    path : str or Path, optional
        YAML mapping of the scenario's ``diagnosis:`` keys (``thresholds``, ``poles``, ``method``,
        ...), or a scenario file (its ``diagnosis:``).
    method : str, optional
        ``paper`` or ``robust``; overrides the file's ``method``.

    Returns
    -------
    Diagnosis

    Raises
    ------
    ConfigError
        Missing file, unknown key or bad value (named ``FILE.key``).
    """
    from diagbench.simulation.scenario import read_diagnosis
    from diagbench.core.schema import load_yaml

    data, where = {}, "diagnosis"
    if path is not None:
        data, where = load_yaml(path, "diagnosis file"), str(path)
        if "diagnosis" in data:
            data, where = data["diagnosis"] or {}, f"{path}.diagnosis"
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping of diagnosis settings, got {type(data).__name__}")
    if method is not None:
        data = {**data, "method": method}
        where = f"{where} (--method {method})" if path is not None else "--method"
    return read_diagnosis(dict(data), where)


def check_faults(faults, inp, where: str = "faults") -> list:
    """Refuse a fault that acts on no diagnosed sample of a log; note one that starts before it.

    Parameters
    ----------
    faults : sequence of Fault
    inp : ModelInputs
        The diagnosed pieces (log time in :attr:`~ModelInputs.log_time`).
    where : str
        The faults file, for the message.

    Returns
    -------
    list of str
        Notes: a fault that starts before the log's first diagnosed sample acts from it on
        (its detection delay still counts from its start).

    Raises
    ------
    ConfigError
        ``FILE[i].start: ... outside the log ...``, naming the log and its time span.
    """
    notes = []
    for i, f in enumerate(faults):
        for k, log in enumerate(inp.logs):
            lt = inp.log_time[inp.log_index == k]
            t0, t1 = float(lt.min()), float(lt.max())
            key, val = ("start", f.start) if f.start > t1 + 1e-9 else ("end", f.end)
            if key == "start" or (f.end is not None and f.end <= t0 + 1e-9):
                raise ConfigError(f"{where}[{i}].{key}: {val:g} s is outside the log {Path(log).name} "
                                  f"(diagnosed log time {t0:.2f}-{t1:.2f} s); fault times are seconds since the "
                                  "file's first sample")
            if f.start < t0 - 1e-9:
                notes.append(f"{where}[{i}]: the {f.kind} fault on {f.sensor} starts at {f.start:g} s, before the "
                             f"first diagnosed sample of {Path(log).name} ({t0:.2f} s): it acts from there on")
    return notes


# ------------------------------------------------------------------ diagnosis
@dataclass
class SegmentDiagnosis:
    """One gap-free piece of a log, diagnosed on the ECU grid.

    Parameters
    ----------
    log : int
        Index of the log (into :attr:`LogDiagnosis.logs`).
    t, steer, speed : ndarray (T,)
        Seconds of log time of each ECU step, road-wheel angle [rad], speed [m/s].
    logged, measured : ndarray (T, 3)
        The sensors as logged and as the diagnosis saw them (plus the injected faults) [SI].
    fault_active, enabled : ndarray (T,) of bool
        A fault acts; the observers have settled after the piece's (re)start.
    output : DiagnosisOutput
        Estimates, their std (robust), residuals (one run; no bit set while settling).
    """

    log: int
    t: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    logged: np.ndarray
    measured: np.ndarray
    fault_active: np.ndarray
    output: object
    enabled: np.ndarray


@dataclass
class LogDiagnosis:
    """The diagnosis of one or several logs (what :mod:`diagbench.reporting.diagnose` writes).

    Parameters
    ----------
    vehicle : VehicleParams
    diagnosis : Diagnosis
    faults : list of Fault
    logs : tuple of str
        The files, in ``--data`` order.
    segments : list of SegmentDiagnosis
        In log order, then time order.
    bank : object
        The observer bank that ran (one for all pieces).
    findings : list of str
        What was done to put the logs on the ECU grid.
    settle : float
        Seconds after each (re)start without decisions [s].
    warnings : list of str
        What limits the verdict: an uncalibrated vehicle for the robust method, logs that reach
        regimes the calibration did not (:func:`calibration_warnings`).
    """

    vehicle: object
    diagnosis: object
    faults: list
    logs: tuple
    segments: list
    bank: object
    findings: list = field(default_factory=list)
    settle: float = 0.0
    warnings: list = field(default_factory=list)

    def of_log(self, k: int) -> list:
        """The pieces (:class:`SegmentDiagnosis`) of log ``k``."""
        return [s for s in self.segments if s.log == k]


def _ecu_grid(t, cols: dict, rate: float):
    """Columns of one piece on ``t[0] + k / rate`` (linear interpolation)."""
    n = int(np.floor((t[-1] - t[0]) * rate + 1e-6)) + 1
    tg = t[0] + np.arange(n) / rate
    return tg, {k: np.interp(tg, t, v) for k, v in cols.items()}


def settled(res, n: int, off=None):
    """``res`` with no residual bit set in the first ``n`` ECU steps (sums and decisions follow).

    Parameters
    ----------
    res : Residuals
        Evaluated residuals of a batch (bits ``(runs, T)``).
    n : int
        ECU steps without decisions while the observers settle.
    off : ndarray (T,) of bool, optional
        Further steps without decisions (beyond the calibration, :func:`beyond_calibration`).

    Returns
    -------
    Residuals
    """
    from diagbench.diagnosis.residuals import SUMS, signature_matches

    bits = {k: np.concatenate([np.zeros_like(b[:, :n]), b[:, n:]], axis=1) for k, b in res.bits.items()}
    if off is not None:
        bits = {k: np.where(np.asarray(off, bool)[None, :], np.zeros_like(b), b) for k, b in bits.items()}
    sums = {s: bits[a] + bits[b] for s, (a, b) in SUMS.items()}
    return replace(res, bits=bits, sums=sums, decision=signature_matches(sums))


def ecu_pieces(inputs, rate: float) -> tuple:
    """Each gap-free piece of the logs on the ECU grid ``t[0] + k / rate`` (linear interpolation).

    Parameters
    ----------
    inputs : list of ModelInputs
        One per log (or several logs side by side).
    rate : float
        ECU rate [Hz].

    Returns
    -------
    tuple
        ``(pieces, findings, logs)``: ``(log index, t, columns)`` per piece (``t`` in seconds of log
        time; columns ``steer, speed`` and the sensors, SI), what was resampled, the log files.
    """
    findings, pieces, logs = [], [], []
    for inp in inputs:
        k0 = len(logs)
        logs += list(inp.logs)
        resample = abs(inp.dt * rate - 1.0) > 1e-6
        if resample:
            findings.append(f"{', '.join(Path(p).name for p in inp.logs)}: logged at {1 / inp.dt:g} Hz, put on the "
                            f"{rate:g} Hz ECU grid by linear interpolation")
        for a, b in inp.segments:
            cols = {"steer": inp.steer[a:b], "speed": inp.speed[a:b],
                    **{s: inp.y[a:b, j] for j, s in enumerate(SENSORS)}}
            t = inp.log_time[a:b]
            if resample:
                t, cols = _ecu_grid(t, cols, rate)
            pieces.append((k0 + int(inp.log_index[a]), t, cols))
    return pieces, findings, logs


def diagnose_inputs(vehicle, inputs, diagnosis, faults=(), seed: int = 0, settle: float = SETTLE) -> LogDiagnosis:
    """Diagnose measured model inputs piece by piece, with faults injected in log time.

    Parameters
    ----------
    vehicle : VehicleParams
        The observers' model.
    inputs : ModelInputs or list of ModelInputs
        From :func:`~diagbench.measurements.inputs.model_inputs`, one per log (logs may have
        different rates: each is put on the ECU grid).
    diagnosis : Diagnosis
        Method, thresholds, poles, ECU rate, ...
    faults : sequence of Fault
        Injected onto the logged signals (SI; times in seconds of log time).
    seed : int
        Seed of the ``noise`` faults (log ``k`` draws from ``SeedSequence(seed).spawn(n_logs)[k]``).
    settle : float
        No residual bit in the first ``settle`` seconds of each piece: the observers restart from
        the steady state of the first steer, so a piece that starts mid-manoeuvre shows a transient.

    Returns
    -------
    LogDiagnosis

    Raises
    ------
    ConfigError, ObservabilityError
        The observer bank cannot be built for the vehicle over the logged speeds.
    """
    from diagbench.diagnosis.calibration import BEYOND_HOLD, beyond_calibration, calibration_warnings, real_driving
    from diagbench.diagnosis.methods import make_bank, run_diagnosis
    from diagbench.simulation.faults import apply_faults, fault_active_mask

    inputs = list(inputs) if isinstance(inputs, (list, tuple)) else [inputs]
    faults = list(faults)
    rate = float(diagnosis.ecu_rate)
    pieces, findings, logs = ecu_pieces(inputs, rate)
    lo = min(float(np.min(c["speed"])) for _, _, c in pieces)
    hi = max(float(np.max(c["speed"])) for _, _, c in pieces)
    diagnosis = real_driving(diagnosis)
    bank = make_bank(vehicle, diagnosis, (lo, hi))
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(len(logs))]
    segs, outside, n_all, peak, suspended = [], 0, 0, 0.0, 0
    for k, t, cols in pieces:
        logged = {s: cols[s][None, :] for s in SENSORS}
        meas = apply_faults(faults, t, logged, [rngs[k]])
        y = np.stack([meas[s] for s in SENSORS], axis=-1)
        out = run_diagnosis(vehicle, diagnosis, cols["steer"][None], cols["speed"][None], y, bank=bank)
        me = getattr(vehicle, "model_error", None)
        if me is not None:  # the logged |a_y| against the calibrated bands
            outside += int(np.sum(~me.lookup("ay", np.abs(cols["ay"]), cols["speed"])[2]))
            n_all, peak = n_all + t.size, max(peak, float(np.max(np.abs(cols["ay"]))))
        n = min(t.size, int(round(settle * rate)))
        off = beyond_calibration(vehicle, diagnosis, np.abs(cols["ay"]), rate)
        if n or off is not None:
            out = replace(out, residuals=settled(out.residuals, n, off))
        enabled = np.arange(t.size) >= n
        if off is not None:
            enabled &= ~off
            suspended += int(np.sum(off & (np.arange(t.size) >= n)))
        segs.append(SegmentDiagnosis(k, t, cols["steer"], cols["speed"], np.stack([cols[s] for s in SENSORS], -1),
                                     y[0], fault_active_mask(faults, t), out, enabled))
    if settle > 0:
        findings.append(f"observers restarted at the start of each of the {len(segs)} piece(s): no decision in "
                        f"the first {settle:g} s of each while they settle (--settle)")
    if suspended:
        findings.append(f"no decision in {suspended / rate:.2f} s of the logs where |a_y| exceeded the "
                        f"{vehicle.model_error.max_abs_ay:g} m/s^2 the model error was calibrated to, nor "
                        f"{BEYOND_HOLD:g} s after (robust.beyond_calibration: suspend; calibrate on a log that "
                        "reaches the limit)")
    cov = {"outside_share": outside / n_all, "max_abs_ay": peak} if n_all else None
    return LogDiagnosis(vehicle, diagnosis, faults, tuple(logs), segs, bank, findings, float(settle),
                        calibration_warnings(vehicle, diagnosis, cov))


def diagnose(vehicle, data, mapping=None, method=None, diagnosis=None, faults=None, seed: int = 0,
             settle: float = SETTLE, start=None, end=None, keep_held: bool = False) -> LogDiagnosis:
    """Diagnose recorded logs: what ``diagbench diagnose`` computes, without writing anything.

    Parameters
    ----------
    vehicle : VehicleParams, str or Path
        The observers' model: a loaded vehicle, a vehicle file or a shipped name.
    data : Measurement, ModelInputs, str, Path or a list of them
        The logs (loaded, or files and folders loaded as ``compare`` does).
    mapping : str, Path, dict or a list of them, optional
        Column mapping(s) of the files: none, one for all or one per log.
    method : str, optional
        ``paper`` (default) or ``robust``; overrides the ``diagnosis`` file's ``method``.
    diagnosis : str or Path, optional
        A YAML file of the scenario's ``diagnosis:`` keys, or a scenario file.
    faults : str, Path or list of Fault, optional
        Faults injected onto the logged signals (a YAML file in the scenario's ``faults:``
        format, times in seconds of log time).
    seed : int
        Seed of ``noise`` faults.
    settle : float
        Seconds without decisions after each (re)start of the observers [s].
    start, end : float, optional
        Cut each file to ``[start, end]`` seconds of log time.
    keep_held : bool
        Keep sample-and-hold channels raw instead of rebuilding them.

    Returns
    -------
    LogDiagnosis
        One :class:`SegmentDiagnosis` per gap-free piece; ``findings`` says what was done
        to the logs (and which faults fall outside them).

    Examples
    --------
    >>> import diagbench as db
    >>> from diagbench.diagnosis.residuals import DECISIONS
    >>> res = db.diagnose("sedan", "examples/track_log.csv", faults="examples/faults_yaw_bias.yaml")
    >>> yaw = [s.t[s.output.residuals.decision[0] == DECISIONS.index("yaw_rate")] for s in res.segments]
    >>> round(float(min(t[0] for t in yaw if t.size)), 2)    # the 5 deg/s bias starts at 20 s of log time
    20.0
    """
    from vehicle_models.params import VehicleParams, load_vehicle

    from diagbench.measurements.inputs import ModelInputs, model_inputs
    from diagbench.measurements.loader import load_measurement
    from diagbench.measurements.logs import log_mappings
    from diagbench.measurements.measurement import Measurement

    v = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
    items = list(data) if isinstance(data, (list, tuple)) else [data]
    maps = mapping if isinstance(mapping, (list, tuple)) else ([mapping] if mapping is not None else [])
    inputs = []
    for item, mp in zip(items, log_mappings(items, maps)):
        if not isinstance(item, (Measurement, ModelInputs)):
            item = load_measurement(item, mapping=mp, vehicle=v, start=start, end=end,
                                    held="keep" if keep_held else "reconstruct")
        inputs.append(item if isinstance(item, ModelInputs) else model_inputs(item))
    where = str(faults) if isinstance(faults, (str, Path)) else "faults"
    faults = read_faults_file(faults) if isinstance(faults, (str, Path)) else list(faults or [])
    notes = [n for inp in inputs for n in check_faults(faults, inp, where)]
    res = diagnose_inputs(v, inputs, read_diagnosis_file(diagnosis, method), faults, seed=seed, settle=settle)
    res.findings += notes
    return res
