"""Magic Formula tyre: linear limit, peak, symmetry, load sensitivity, linear-range helper."""
import numpy as np
import pytest
from scipy.optimize import brentq

from vehicle_models.component_params import TyreParams
from vehicle_models.params import G, load_vehicle
from vehicle_models.tyres import (
    axle_force,
    axle_linear_limit,
    linear_limit,
    load_transfer_per_ay,
    static_wheel_loads,
    wheel_cornering_stiffness,
    wheel_force,
    wheel_friction,
)

TYRE = TyreParams()
FZ0, C_AXLE, MU = 4000.0, 100_000.0, 1.0


def slope(f, h=1e-7):
    return (f(h) - f(-h)) / (2 * h)


@pytest.mark.parametrize("d", [0.0, 0.1, 0.3, 0.6])
def test_axle_linear_stiffness_with_load_transfer(d):
    k = slope(lambda a: axle_force(a, FZ0 * (1 - d), FZ0 * (1 + d), FZ0, C_AXLE, MU, TYRE))
    expected = C_AXLE * (1 - TYRE.stiffness_load_sensitivity * d**2)
    assert k == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize("r", [0.5, 1.0, 1.4])
def test_wheel_slope_and_peak(r):
    fz = r * FZ0
    cw = 0.5 * C_AXLE * r * (1 - TYRE.stiffness_load_sensitivity * (r - 1))
    assert slope(lambda a: wheel_force(a, fz, FZ0, C_AXLE, MU, TYRE)) == pytest.approx(cw, rel=1e-8)
    assert wheel_cornering_stiffness(fz, FZ0, C_AXLE, TYRE) == pytest.approx(cw, rel=1e-14)
    mu = MU * (1 - TYRE.friction_load_sensitivity * (r - 1))
    assert wheel_friction(fz, FZ0, MU, TYRE) == pytest.approx(mu, rel=1e-14)
    # peak: C atan(x - E (x - atan x)) = pi/2 with x = B alpha, B = Cw / (C D)
    c, e = TYRE.shape, TYRE.curvature
    x_peak = brentq(lambda x: c * np.arctan(x - e * (x - np.arctan(x))) - np.pi / 2, 1e-6, 100.0)
    b = cw / (c * mu * fz)
    a = np.linspace(0.0, 1.0, 200_001)
    f = wheel_force(a, fz, FZ0, C_AXLE, MU, TYRE)
    assert f.max() == pytest.approx(mu * fz, rel=1e-9)
    assert a[np.argmax(f)] == pytest.approx(x_peak / b, abs=2e-5)
    # far past the peak the force tends to D sin(C pi/2)
    assert wheel_force(1e6, fz, FZ0, C_AXLE, MU, TYRE) == pytest.approx(mu * fz * np.sin(c * np.pi / 2), rel=1e-4)


def test_odd_in_slip_and_lifted_wheel():
    a = np.linspace(-0.5, 0.5, 101)
    f = wheel_force(a, 3000.0, FZ0, C_AXLE, MU, TYRE)
    np.testing.assert_allclose(f, -f[::-1], atol=1e-9)
    zero = wheel_force(a, np.array([0.0, -50.0])[:, None], FZ0, C_AXLE, MU, TYRE)
    assert np.all(zero == 0.0)


def test_broadcasting_matches_scalar_calls():
    alpha = np.array([-0.2, 0.01, 0.3])[:, None]
    fz = np.array([0.0, 1000.0, 4000.0, 7000.0])[None, :]
    out = wheel_force(alpha, fz, FZ0, C_AXLE, MU, TYRE)
    assert out.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert out[i, j] == wheel_force(float(alpha[i, 0]), float(fz[0, j]), FZ0, C_AXLE, MU, TYRE)


def test_friction_scales_force_limit():
    a = np.linspace(0, 0.5, 500_001)
    for mu in (0.3, 0.8):
        assert wheel_force(a, FZ0, FZ0, C_AXLE, mu, TYRE).max() == pytest.approx(mu * FZ0, rel=1e-8)


def test_linear_limit_small_fraction_matches_series():
    # Fy = D C x (1 - x^2 ((1+E)/3 + C^2/6) + O(x^4)), x = B alpha
    frac = 1e-3
    alpha, ay = axle_linear_limit(C_AXLE, FZ0, MU, TYRE, fraction=frac)
    c, e = TYRE.shape, TYRE.curvature
    b = 0.5 * C_AXLE / (c * MU * FZ0)
    x = np.sqrt(frac / ((1 + e) / 3 + c**2 / 6))
    assert alpha == pytest.approx(x / b, rel=1e-2)
    assert ay == pytest.approx((1 - frac) * C_AXLE * alpha / (2 * FZ0 / G), rel=1e-12)


def test_linear_limit_with_load_transfer_solves_its_definition():
    v = load_vehicle("sedan")
    lim = linear_limit(v, 0.1)
    fz0f, fz0r = static_wheel_loads(v)
    # independent steady-state load transfer: roll phi = Ms hs ay / (ks - Ms g hs)
    mh = v.sprung_mass * v.roll_arm
    for slip, ay, fz0, c_ax, share in (
        (lim.slip_front, lim.ay_front, fz0f, v.cornering_stiffness_front, v.tyres.roll_stiffness_front_share),
        (lim.slip_rear, lim.ay_rear, fz0r, v.cornering_stiffness_rear, 1 - v.tyres.roll_stiffness_front_share),
    ):
        phi = mh * ay / (v.roll_stiffness - mh * G)
        dfz = (share * v.roll_stiffness * phi + 2 * fz0 / G * ay * (v.cg_height - v.roll_arm)) / v.track
        f = axle_force(slip, fz0 - dfz, fz0 + dfz, fz0, c_ax, v.friction, v.tyres)
        assert f == pytest.approx(0.9 * c_ax * slip, rel=1e-9)
        assert f == pytest.approx(2 * fz0 / G * ay, rel=1e-9)
    assert lim.ay == min(lim.ay_front, lim.ay_rear)
    assert 0.2 * G < lim.ay < v.friction * G
    # load transfer shrinks the linear range
    no_lt, _ = axle_linear_limit(v.cornering_stiffness_front, fz0f, v.friction, v.tyres, 0.1, 0.0)
    assert lim.slip_front < no_lt
    assert all(t > 0 for t in load_transfer_per_ay(v))
