"""Convert the comma2k19 example segment (a folder of per-channel arrays) to a canonical diagbench CSV.

The folder holds each channel as ``NAME.npy`` with its own time base ``NAME_t.npy`` (CAN speed and
steering-wheel angle at about 89 Hz, a phone IMU at 104 Hz in its device frame).  The project's own
loader reads it as it comes, with examples/mappings/comma2k19.yaml: the channels go onto one uniform
grid, the device axes onto ISO 8855 (x forward, y left, z up), and everything it did is printed.
The CSV is in SI with plain canonical names (time, speed, steer, ay, yaw_rate, roll_rate,
steering_wheel), ready for ``diagbench compare --data`` without a mapping.

    python examples/comma2k19_to_csv.py [FOLDER] [OUT.csv]

FOLDER defaults to shared/data/comma2k19-example beside the repository, OUT.csv to
comma2k19_canonical.csv in the current folder.  Exit 2 with a one-line message on bad input.
"""
import sys
from pathlib import Path

from diagbench.core.errors import DiagbenchError
from diagbench.measurements import load_measurement

HERE = Path(__file__).resolve().parent
MAPPING = HERE / "mappings" / "comma2k19.yaml"
DEFAULT = HERE.parent.parent / "shared" / "data" / "comma2k19-example"


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    folder = Path(args[0]) if args else DEFAULT
    out = Path(args[1]) if len(args) > 1 else Path("comma2k19_canonical.csv")
    try:
        m = load_measurement(folder, MAPPING)
    except DiagbenchError as err:
        print(f"comma2k19_to_csv: error: {err}", file=sys.stderr)
        return 2
    for f in m.findings:
        print(f"note: {f}")
    for w in m.quality.warnings:
        print(f"warning: {w}")
    m.to_csv(out)
    print(f"wrote {out}: {m.time.size} samples at {m.quality.rate_hz:.4g} Hz over {m.duration:.2f} s "
          f"({', '.join(m.signals)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
