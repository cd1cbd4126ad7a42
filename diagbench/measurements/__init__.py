"""Measurement import: CSV, Racelogic VBOX ``.vbo``, MDF4, MAT, a folder of per-channel ``.npy`` arrays ->
canonical signals in SI.

Canonical signals (ISO 8855, SI): ``time`` [s], ``speed`` [m/s], ``steer`` [rad, front
road-wheel angle], ``ay`` [m/s^2], ``yaw_rate`` [rad/s], ``roll_rate`` [rad/s]; optional
``roll`` [rad] and ``steering_wheel`` [rad] (``steer = steering_wheel / ratio``).
Header unit suffixes (``yaw_rate [deg/s]``, ``speed (km/h)``) are honoured.

A mapping (YAML file or dict) lets real logs load without editing::

    format: vbo                 # csv | vbo | mdf | mat | npy; default from the file suffix (npy: a folder)
    steering_ratio: 15.5        # optional; else the vehicle's steering.ratio
    check_units: true           # plausibility checks of units (default true)
    delimiter: ";"              # csv only (default: sniffed from the header line)
    decimal: ","                # csv only (default "."; "," read by itself in a ';' file of decimal commas)
    time: {column: time, unit: hhmmss}      # unit: any time unit or hhmmss (UTC HHMMSS.SS)
    columns:
      speed: {column: velocity, unit: km/h}
      yaw_rate: {column: Yaw_Rate, unit: deg/s, sign: -1, offset: 0.0}
      ay: Lat_Acc               # shorthand: the column name only

A mapped signal is ``sign * scale * raw`` in ``unit`` (mapping unit, else the file's
unit, else SI) plus ``offset`` (a number in that unit, or a quantity such as
``"0.2 deg/s"``).  Signals the mapping does not name are looked up by their canonical
name.

Logs as they come off a test track (:func:`load_measurement`, in this order):

0. channels on their own time bases (a folder of ``NAME.npy`` + ``NAME_t.npy``, MDF4 channel
   groups on different rasters) are put on one uniform grid (:mod:`.multirate`); exact duplicate
   rows and repeated time stamps are dropped (the first row of each time stamp kept); a time
   column without a unit that reads as milliseconds is refused;
1. ``start``/``end`` cut the log (seconds since its first sample) before anything is judged;
2. units are judged on the whole channel (99th percentile of ``|x|``, and kinematics):
   a wrong unit is an error that names the likely one (``is it deg?``);
3. a gap (step > ``GAP_FACTOR`` x median) or time going backwards splits the log into
   segments; segments shorter than ``min_segment`` are left out;
4. sample-and-hold channels (CAN at 10-50 Hz in a 100 Hz log) are detected from their run
   lengths and rebuilt by interpolation between their updates (``held="keep"`` leaves them);
5. impossible values (NaN/inf, beyond :data:`LIMITS`, isolated spikes) are invalid: runs up
   to :data:`BRIDGE_MAX_S` are bridged by linear interpolation, longer ones cut the segment.

Nothing is dropped silently: ``Measurement.findings`` says what was done, ``raw`` keeps the
whole file in SI, ``valid`` marks the bridged samples, ``segments``/``dropped`` say what was
kept and what was left out, and ``quality`` describes the file as read (after the cut).

Submodules: :mod:`.mapping` (mapping schema), :mod:`.readers` (the readers by format: :mod:`.text_formats`,
:mod:`.binary_formats`, returning a :mod:`.raw_table`), :mod:`.multirate`
(channels on their own time bases), :mod:`.quality` (quality report), :mod:`.loader` (the steps),
:mod:`.segments`, :mod:`.held`, :mod:`.cleaning`,
:mod:`.plausibility` (unit checks), :mod:`.records`, :mod:`.measurement`, :mod:`.inputs` (the
model's inputs from a log) and :mod:`.logs` (the log loader of the commands); their public
names are re-exported here.
"""
from __future__ import annotations

from diagbench.measurements.binary_formats import read_mat_table, read_mdf_table
from diagbench.measurements.cleaning import BRIDGE_MAX_S, LIMITS, find_spikes
from diagbench.measurements.held import detect_held, reconstruct_held
from diagbench.measurements.inputs import MIN_MODEL_SPEED, MIN_PIECE, ModelInputs, model_inputs
from diagbench.measurements.loader import load_measurement
from diagbench.measurements.logs import load_inputs, load_logs, log_mappings
from diagbench.measurements.mapping import (
    CANONICAL, FORMATS, REQUIRED, SIGNALS, ColumnMapping, ColumnSpec, mapping_from_dict, read_mapping_file,
)
from diagbench.measurements.measurement import Measurement
from diagbench.measurements.quality import GAP_FACTOR, IRREGULAR_TOL, MAX_LISTED, SPIKE_K, SPIKE_WINDOW, QualityReport, quality_report
from diagbench.measurements.raw_table import RawTable
from diagbench.measurements.readers import READERS
from diagbench.measurements.records import DroppedSegment, Finding, HeldChannel, Segment
from diagbench.measurements.text_formats import parse_hhmmss, read_csv_table, read_vbo_table, split_header

__all__ = [
    "CANONICAL", "REQUIRED", "SIGNALS", "FORMATS", "ColumnSpec", "ColumnMapping", "Measurement", "QualityReport",
    "load_measurement", "read_mapping_file", "mapping_from_dict", "parse_hhmmss", "quality_report", "READERS",
    "RawTable", "split_header", "read_csv_table", "read_vbo_table", "read_mat_table", "read_mdf_table",
    "find_spikes", "GAP_FACTOR", "IRREGULAR_TOL", "MAX_LISTED", "SPIKE_K", "SPIKE_WINDOW",
    "LIMITS", "BRIDGE_MAX_S", "detect_held", "reconstruct_held",
    "Finding", "Segment", "DroppedSegment", "HeldChannel",
    "ModelInputs", "model_inputs", "MIN_MODEL_SPEED", "MIN_PIECE", "load_logs", "load_inputs", "log_mappings",
]
