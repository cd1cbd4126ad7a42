"""Minimal detectable (isolated) sensor bias per method, as a function of speed and |a_y|.

    python benchmarks/minimal_detectable_fault.py [--runs 3] [--figure docs/img/minimal_detectable_fault.png]

Steady cornering at each speed and lateral acceleration (a straight run for
0), fault-free, with the paper's method and the robust one on the same seeds;
the minimal bias is computed from the fault-free residuals and limits
(:func:`diagbench.diagnosis.detectability.minimal_detectable_bias`, checked against
injected faults in ``tests/diagnosis/test_detectability.py``).  NaN (a gap in the
figure) = the method false-alarms there without any fault.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import diagbench as db
from diagbench.diagnosis.detectability import minimal_detectable_bias

ROOT = Path(__file__).resolve().parents[1]
SPEEDS = (10.0, 20.0, 30.0)
AYS = (0.0, 2.0, 4.0, 6.0, 8.0)
SCALE = {"ay": (1.0, "m/s²"), "yaw_rate": (180 / np.pi, "deg/s"), "roll_rate": (180 / np.pi, "deg/s")}


def measure(runs: int) -> dict:
    base = db.load_scenario(ROOT / "fault_scenarios" / "robust_dlc_100kmh.yaml").replace(duration="10 s", seed=5)
    out = {}
    for v in SPEEDS:
        for ay in AYS:
            man = ({"kind": "straight", "speed": v} if ay == 0 else
                   {"kind": "steady_state", "speed": v, "radius": v * v / ay})
            for method in ("paper", "robust"):
                r = db.simulate(base.replace(maneuver=man, method=method), runs)
                out[(method, v, ay)] = {s: minimal_detectable_bias(r, s, 0.95, start=5.0) for s in SCALE}
            print(f"v {v:4.0f} m/s, a_y {ay:3.0f} m/s²: " + "  ".join(
                f"{m}: " + ", ".join(f"{s} {out[(m, v, ay)][s] * SCALE[s][0]:.2f}" for s in SCALE)
                for m in ("paper", "robust")), flush=True)
    return out


def figure(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, sensor in zip(axes, SCALE):
        k, unit = SCALE[sensor]
        for v, color in zip(SPEEDS, ("C0", "C1", "C2")):
            for method, ls in (("paper", "--"), ("robust", "-")):
                ax.plot(AYS, [out[(method, v, a)][sensor] * k for a in AYS], ls=ls, color=color, marker="o",
                        ms=3, label=f"{method}, {v:.0f} m/s")
        ax.set_xlabel("|a_y| [m/s²]")
        ax.set_ylabel(f"minimal isolated bias [{unit}]")
        ax.set_title(sensor, fontsize=10)
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle("Minimal detectable sensor bias (95 % of instants), steady cornering; gap = false alarms", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    print(f"figure -> {path}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--figure", default=str(ROOT / "docs" / "img" / "minimal_detectable_fault.png"))
    a = ap.parse_args()
    figure(measure(a.runs), Path(a.figure))
