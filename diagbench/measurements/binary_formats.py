"""Binary logs: MATLAB ``.mat``, MDF4 and a folder of per-channel NumPy arrays -> :class:`~.raw_table.RawTable`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from diagbench.core.errors import DataError
from diagbench.measurements.mapping import ColumnMapping
from diagbench.measurements.raw_table import RawTable, check_size

__all__ = ["read_mat_table", "read_mdf_table", "read_npy_dir", "npy_channels"]


def read_mat_table(path: Path, m: ColumnMapping, progress=None) -> RawTable:
    """MATLAB ``.mat`` (v4 to v7) via :func:`scipy.io.loadmat`: 1-D numeric variables,
    at the top level or as fields of structs (``s.yaw_rate``, also reachable as ``yaw_rate``).

    Parameters
    ----------
    path : Path
    m : ColumnMapping
    progress : callable, optional
        Not called (the file is read at once).

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        Not a MAT file, or MAT v7.3.
    """
    import scipy.io

    check_size(path)
    try:
        data = scipy.io.loadmat(str(path), simplify_cells=True)
    except NotImplementedError:
        raise DataError(f"{path}: MAT v7.3 (HDF5) files are not supported; save with '-v7' or export CSV") from None
    except Exception as err:  # scipy raises several types for a non-MAT file
        raise DataError(f"{path}: cannot read as a MAT file ({err})") from None
    cols: dict[str, np.ndarray] = {}
    aliases: dict[str, str] = {}

    def walk(prefix, obj):
        for k, v in obj.items():
            if k.startswith("__"):
                continue
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                walk(name + ".", v)
            else:
                a = np.asarray(v)
                if a.dtype.kind in "biuf" and a.ndim == 1 and a.size >= 2:
                    cols[name] = a.astype(float)
                    if prefix:
                        aliases.setdefault(k, name)

    walk("", data)
    aliases = {k: v for k, v in aliases.items() if k not in cols}
    return RawTable(cols, {}, aliases)


def read_mdf_table(path: Path, m: ColumnMapping, progress=None) -> RawTable:
    """MDF4 via asammdf (optional: ``pip install diagbench[mdf]``).

    Channels are loaded lazily; ``time`` is the master time of the channels used when they
    share one raster; channel groups on different rasters are put on one uniform grid by
    :func:`~.multirate.resample` (the span they all cover; said in ``quality.notes``).

    Parameters
    ----------
    path : Path
    m : ColumnMapping
    progress : callable, optional
        ``progress(channels_read, channels)`` as the channels used are read.

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        asammdf missing, or not an MDF file.
    """
    try:
        from asammdf import MDF
    except ImportError:
        raise DataError(f"{path}: reading MDF files needs the asammdf package: install diagbench[mdf]") from None
    check_size(path)
    try:
        mdf = MDF(str(path))
    except Exception as err:
        raise DataError(f"{path}: cannot read as an MDF file ({err})") from None
    names = [n for n in mdf.channels_db if not n.startswith("$")]
    units: dict[str, str] = {}
    table = RawTable({n: None for n in names + (["time"] if "time" not in names else [])}, units)

    def loader(wanted):
        from diagbench.measurements.multirate import resample

        sigs = {}
        todo = [n for n in wanted if n != "time" or "time" in names]
        for i, n in enumerate(todo):
            if progress:
                progress(i, len(todo))
            sigs[n] = mdf.get(n)
        if progress and todo:
            progress(len(todo), len(todo))
        if not sigs:
            raise DataError(f"{path}: no channel to read")
        for n, s in sigs.items():
            units[n] = str(getattr(s, "unit", "") or "") or None
        chans = {n: (np.asarray(s.timestamps, float), np.asarray(s.samples, float)) for n, s in sigs.items()}
        same = all(len(c[0]) == len(next(iter(chans.values()))[0]) and np.array_equal(c[0], next(iter(
            chans.values()))[0]) for c in chans.values())
        if same:  # one raster: read as recorded
            base = next(iter(chans.values()))[0]
            out = {n: c[1] for n, c in chans.items()}
        else:  # channel groups on different rasters: one uniform grid, said in the notes
            g = resample(chans, str(path))
            table.notes.extend(g.notes)
            base, out = g.time, dict(g.values)
        if "time" in wanted and "time" not in names:
            out["time"] = np.asarray(base, float)
            units["time"] = "s"
        return out

    table.loader = loader
    return table


_AXES = "xyz"


def npy_channels(path: Path) -> dict:
    """The per-channel arrays of a folder: ``NAME.npy`` with its time base ``NAME_t.npy`` -> {NAME: (values, t)}.

    Parameters
    ----------
    path : Path
        A folder.

    Returns
    -------
    dict
        NAME -> (path of the values, path of the time base); empty when there is none.
    """
    files = {p.name: p for p in path.iterdir() if p.is_file() and p.suffix == ".npy"}
    return {n[:-4]: (p, files[n[:-4] + "_t.npy"]) for n, p in sorted(files.items())
            if not n.endswith("_t.npy") and n[:-4] + "_t.npy" in files}


def read_npy_dir(path: Path, m: ColumnMapping, progress=None) -> RawTable:
    """A folder of per-channel NumPy arrays, each ``NAME.npy`` with its own time base ``NAME_t.npy``.

    A 1-D array (or one column) is the column ``NAME``; a 2-D array of k columns gives ``NAME.0`` ...
    ``NAME.k-1`` (also ``NAME.x``, ``NAME.y``, ``NAME.z`` for three).  The channels the mapping uses
    are put on one uniform grid (:func:`~.multirate.resample`, said in ``notes``), which is the
    ``time`` column; the time bases share one clock, in seconds unless the mapping's ``time.unit`` says.
    Arrays are memory-mapped; only the channels used are read.

    Parameters
    ----------
    path : Path
        The folder.
    m : ColumnMapping
    progress : callable, optional
        Not called (the arrays are memory-mapped).

    Returns
    -------
    RawTable

    Raises
    ------
    DataError
        No ``NAME.npy`` + ``NAME_t.npy`` pair, an unreadable array, or what :func:`~.multirate.resample` refuses.
    """
    from diagbench.measurements.multirate import resample

    pairs = npy_channels(path)
    if not pairs:
        raise DataError(f"{path}: no per-channel arrays (NAME.npy with its time base NAME_t.npy) in this folder")

    def load(p: Path) -> np.ndarray:
        check_size(p)
        try:
            a = np.load(p, mmap_mode="r", allow_pickle=False)
        except Exception as err:  # numpy raises several types for a broken file
            raise DataError(f"{p}: cannot read as a NumPy array ({type(err).__name__}: {err})") from None
        if a.dtype.kind not in "biuf":
            raise DataError(f"{p}: expected numbers, got an array of {a.dtype}")
        return a

    shapes = {}
    for n, (p, _) in pairs.items():
        a = load(p)
        shapes[n] = a.shape
    cols: dict = {"time": None}
    aliases: dict = {}
    owner: dict = {}
    skipped = []
    for n, shape in shapes.items():
        k = shape[1] if len(shape) == 2 else 1
        if len(shape) > 2:
            skipped.append(f"{n}.npy (shape {shape})")
            continue
        if len(shape) == 1 or k == 1:
            cols[n], owner[n] = None, (n, None)
        else:
            for i in range(k):
                cols[f"{n}.{i}"], owner[f"{n}.{i}"] = None, (n, i)
                if k == 3:
                    aliases[f"{n}.{_AXES[i]}"] = f"{n}.{i}"
    table = RawTable(cols, {}, aliases)
    if skipped:
        table.notes.append(f"not read (only 1-D and 2-D arrays are channels): {', '.join(skipped)}")

    def loader(wanted):
        names = sorted({owner[w][0] for w in wanted if w != "time"})
        if not names:
            raise DataError(f"{path}: no channel to read")
        chans = {n: (np.asarray(load(pairs[n][1]), dtype=float), np.asarray(load(pairs[n][0]), dtype=float))
                 for n in names}
        unit = (m.time.unit if m.time is not None and m.time.unit else None) or "s"
        g = resample(chans, str(path), unit)
        table.notes.extend(g.notes)
        out = {}
        for w in wanted:
            if w == "time":
                out[w] = g.time
            else:
                n, i = owner[w]
                v = g.values[n]
                out[w] = v if i is None else v[:, i]
        return out

    table.loader = loader
    return table
