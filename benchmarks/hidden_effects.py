"""For every catalogue effect: hide it in synthetic data, run explain, print what comes back.

    python benchmarks/hidden_effects.py [--duration 25] [--seed 3]

Columns: hidden and recovered parameters, the cross-validated overall NRMSE of the
baseline and with the verdict, the noise floor (noisy data vs. noise-free
truth on the same window) and the share of the error above it that the
effect removes.  The same datasets as tests/validation/test_loop.py.
"""
import argparse
import time

from diagbench.validation.explain import explain_signals
from diagbench.validation.synth import CATALOGUE_CASES, make_measurement
from vehicle_models.params import load_vehicle


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=25.0)
    ap.add_argument("--seed", type=int, default=3)
    a = ap.parse_args()
    v = load_vehicle("sedan")
    print(f"{'effect':27s} {'hidden':34s} {'ranked 1st / recovered':44s} {'base':>6s} {'with':>6s} {'floor':>6s} "
          f"{'removed':>7s} {'s':>5s}")
    for name, (params, opts) in CATALOGUE_CASES.items():
        t0 = time.time()
        d = make_measurement(v, {name: params}, duration=a.duration, seed=a.seed, **opts)
        r = explain_signals(v, d.t, d.steer, d.speed, d.y)
        top = r.ranking[0]
        base, floor = r.baseline["overall_nrmse"], d.noise_floor(0.0)["overall"]
        rec = ", ".join(f"{k}={x:.4g}" for k, x in top["params"].items()) or "-"
        hid = ", ".join(f"{k}={x:g}" for k, x in params.items()) or "-"
        removed = (base - top["overall_nrmse"]) / (base - floor)
        print(f"{name:27s} {hid:34s} {top['effect'] + ': ' + rec:44s} {base:6.3f} {top['overall_nrmse']:6.3f} "
              f"{floor:6.3f} {removed:7.0%} {time.time() - t0:5.1f}")


if __name__ == "__main__":
    main()
