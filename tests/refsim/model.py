"""Independent two-track + roll reference vehicle (no project code is imported here).

Axes ISO 8855: x forward, y left, z up.  Steer, lateral acceleration and yaw
rate are positive to the left; roll angle ``phi`` and roll rate ``p`` are
positive right side down (a left turn rolls the body right side down).

Body (reference point O on the roll axis, below the sprung-mass CG, moving with
forward speed ``v_x(t)`` prescribed by a speed profile, so ``a_x = dv_x/dt`` is
known)::

    a_y := v_y' + v_x r                              (lateral acceleration of O)
    M a_y - m_s h_s (cos(phi) p' - sin(phi) p^2)     = sum F_y,i - M g sin(theta)
    I_zz r' - I_xz p'                                 = sum (x_i F_y,i - y_i F_x,i)
    I_xx p' - I_xz r' - m_s h_s cos(phi) a_y         = m_s g h_s sin(phi + theta) - K_phi phi - C_phi p

``theta(t)`` is the road's bank angle (:attr:`Inputs.bank`, default 0), positive right side down
like the roll angle; the equations are written in the road frame (the tyres' plane), where gravity
is ``(0, -g sin(theta), -g cos(theta))``: a positive bank pulls the car to the right.  The
sprung-mass CG sits at ``h_s (0, -sin(phi), cos(phi))`` above the roll axis, so gravity's roll
moment is ``m_s g h_s sin(phi + theta)``.  Neglected: ``cos(theta)`` in the wheel loads (0.14 %
at 3 deg) and the road frame's own roll acceleration ``theta''`` (``I_xx theta''`` is about 2 %
of ``K_phi phi`` for a 3-deg bank reached in 1 s at 1 m/s^2).

``I_xx`` is the sprung-mass roll inertia about the roll axis, ``I_xz = ∫ x z dm``
(ISO).  The sedan-like car has ``I_xz = 0``, the SUV-like car a small
positive value.  Gyroscopic and pitch/heave motions are not modelled.

Four tyres at ``(x_i, y_i) = (l_f, +t/2), (l_f, -t/2), (-l_r, +t/2), (-l_r, -t/2)``
(FL, FR, RL, RR).  Slip angle of wheel ``i``::

    alpha_i = delta_i - atan2(v_y + r x_i, v_x - r y_i)     (delta_i = delta_w front, 0 rear)

Tyre curve (per wheel, wheel frame)::

    F_y,i = mu F_z,i tanh(C_i alpha_i / (mu F_z,i)),   C_i = c_axle F_z,i^ref

with ``F_z,i^ref`` the static load by default (the axle stiffness
``2 c F_z0`` does not depend on load transfer in the linear range) or, with
``load_sensitive=True``, the instantaneous load (longitudinal load transfer then
moves stiffness from the front axle to the rear one under braking; lateral load
transfer cancels in the axle sum to first order).  The force acts in the body
frame as ``F_y cos(delta_i)`` laterally and ``-F_y sin(delta_i)`` longitudinally.
Drive and brake forces are not modelled in the lateral and yaw balance (the
speed is prescribed).

Wheel loads::

    F_z,i = F_z0,i  -/+ M a_x h_cg / (2 L)                    (front -, rear +)
                    -/+ dF_axle                               (left -, right +)
    dF_axle = [share_axle (K_phi phi + C_phi p) + (m_s,axle h_ra + m_u,axle h_u) a_y] / t

``share_front`` is the roll-stiffness share, ``h_ra = h_cg - h_s`` the roll-axis
height, ``h_u`` the unsprung-mass CG height (the wheel radius), the axle masses
split by the static weight distribution.  ``a_y`` in the load transfer is found by
:data:`LOAD_PASSES` fixed-point passes started from ``v_x r`` (no algebraic loop
in the integrator).  Loads are floored at 1 N.

Steering path: the *logged* steer is the steering-system input ``delta(t)``
(road-wheel angle); the tyres see ``delta(t - dead_time)``, through a first-order
lag ``tau d' = delta - d`` if any, minus the compliance loss ``k F_yf``
(``F_yf`` the sum of the two front tyre forces; solved by Newton steps per
evaluation).  Tyre relaxation (optional): per wheel
``sigma alpha_lag' + v_x alpha_lag = v_x alpha``, the force uses ``alpha_lag``.

The right-hand side is written once and evaluated either on Python floats (the
integrator, fast) or on numpy arrays of many time points (the outputs).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

__all__ = ["G", "RefCar", "SEDAN", "SUV", "CARS", "Inputs", "Options", "Simulation", "simulate",
           "steady_state", "linear_gains", "linear_equivalent_yaml", "tyre_force", "LOAD_PASSES"]

G = 9.80665
#: fixed-point passes for the a_y used in the lateral load transfer
LOAD_PASSES = 2
#: Newton steps of the steering-compliance loss (no relaxation)
COMPLIANCE_STEPS = 3


@dataclass(frozen=True)
class RefCar:
    """A reference car, SI units.  ``c_front``/``c_rear`` are cornering stiffness per unit wheel load [1/rad]."""

    name: str
    mass: float
    sprung_mass: float
    h_s: float           # sprung-mass CG above the roll axis [m]
    cg_height: float     # total CG above ground [m]
    lf: float
    lr: float
    track: float
    width: float
    izz: float
    ixx: float           # sprung mass about the roll axis
    ixz: float
    roll_stiffness: float
    roll_damping: float
    share_front: float   # front share of the roll stiffness
    c_front: float       # [N/rad per N of wheel load]
    c_rear: float
    friction: float = 1.0
    wheel_radius: float = 0.31
    steering_ratio: float = 15.0
    default_speed: float = 20.0

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr

    @property
    def static_loads(self) -> tuple[float, float]:
        """Static load of one front wheel, one rear wheel [N]."""
        L = self.wheelbase
        return self.mass * G * self.lr / (2 * L), self.mass * G * self.lf / (2 * L)

    @property
    def axle_stiffness(self) -> tuple[float, float]:
        """Linear-range axle cornering stiffness (two tyres at static load) [N/rad]."""
        f, r = self.static_loads
        return 2 * self.c_front * f, 2 * self.c_rear * r

    @property
    def understeer_gradient(self) -> float:
        cf, cr = self.axle_stiffness
        return self.mass / self.wheelbase * (self.lr / cf - self.lf / cr)


SEDAN = RefCar(name="refsedan", mass=1600.0, sprung_mass=1420.0, h_s=0.48, cg_height=0.56, lf=1.15, lr=1.55,
               track=1.56, width=1.82, izz=2650.0, ixx=720.0, ixz=0.0, roll_stiffness=85000.0,
               roll_damping=5500.0, share_front=0.57, c_front=11.0, c_rear=19.0, steering_ratio=15.0)
SUV = RefCar(name="refsuv", mass=2150.0, sprung_mass=1900.0, h_s=0.60, cg_height=0.72, lf=1.30, lr=1.55,
             track=1.64, width=1.92, izz=4100.0, ixx=1250.0, ixz=60.0, roll_stiffness=140000.0,
             roll_damping=9000.0, share_front=0.60, c_front=10.5, c_rear=15.1, steering_ratio=16.0)
CARS = {"sedan": SEDAN, "suv": SUV}


def tyre_force(alpha, c_alpha, fz, mu, tanh=np.tanh):
    """``mu F_z tanh(C alpha / (mu F_z))`` [N]."""
    mf = mu * fz
    return mf * tanh(c_alpha * alpha / mf)


@dataclass(frozen=True)
class Options:
    """The true car's extras (hidden physics)."""

    dead_time: float = 0.0
    lag: float = 0.0                # steering first-order lag [s]
    compliance: float = 0.0         # [rad/N]
    relaxation: float = 0.0         # [m]
    stiffness_scale: float = 1.0
    friction: float | None = None   # replaces car.friction
    load_sensitive: bool = False


@dataclass
class Inputs:
    """Steer (steering-system input, road-wheel angle) and speed on a fine uniform grid.

    ``jump``: the steer jumps at this time (a start with a steer step): before it, the steer is
    ``before``; the grid value at the jump's grid point is the value after it.  The integrator is
    stopped at the time the tyres see the jump, with :attr:`left` set for the segment before it.
    """

    t0: float
    dt: float
    steer: np.ndarray
    speed: np.ndarray
    ax: np.ndarray
    jump: float = -math.inf
    before: float = 0.0
    bank: np.ndarray | None = None   #: road bank angle theta on the grid [rad] (None: a flat road)

    def __post_init__(self):
        self.n = len(self.steer)
        self.grid = self.t0 + self.dt * np.arange(self.n)
        if self.bank is None:
            self.bank = np.zeros(self.n)
        self._s, self._v, self._a = (self.steer.tolist(), self.speed.tolist(), self.ax.tolist())
        self._b = self.bank.tolist()
        self.left = False

    def _lookup(self, tt, arrs, out):
        u = (tt - self.t0) / self.dt
        ru = round(u)
        if abs(u - ru) < 1e-7:
            u = float(ru)  # exactly on a grid point
        i = int(u)
        if i < 0:
            i, f = 0, 0.0
        elif i >= self.n - 1:
            i, f = self.n - 2, 1.0
        else:
            f = u - i
        for a in arrs:
            out.append(a[i] + f * (a[i + 1] - a[i]))

    def scalar(self, t: float, dead: float):
        """(steer at t - dead, speed, a_x, bank) at a float time (fast linear interpolation)."""
        out = []
        ts = t - dead
        if ts < self.jump - 1e-12 or (self.left and ts <= self.jump + 1e-12):
            out.append(self.before)
        else:
            self._lookup(ts, (self._s,), out)
        self._lookup(t, (self._v, self._a, self._b), out)
        return out

    def array(self, t: np.ndarray, dead: float):
        ts = t - dead
        steer = np.where(ts < self.jump - 1e-12, self.before, np.interp(ts, self.grid, self.steer))
        return (steer, np.interp(t, self.grid, self.speed), np.interp(t, self.grid, self.ax),
                np.interp(t, self.grid, self.bank))


class _Math:
    tanh, atan2, sin, cos = math.tanh, math.atan2, math.sin, math.cos

    @staticmethod
    def floor(a):
        return a if a > 1.0 else 1.0


class _Numpy:
    tanh, atan2, sin, cos = np.tanh, np.arctan2, np.sin, np.cos

    @staticmethod
    def floor(a):
        return np.maximum(a, 1.0)


class Simulation:
    """The true car's ODE for given inputs and options.

    State: ``[v_y, r, phi, p]``, then the steering-lag state if ``lag > 0``, then
    four lagged slips (FL, FR, RL, RR) if ``relaxation > 0``.
    """

    def __init__(self, car: RefCar, inputs: Inputs, opts: Options = Options()):
        self.car, self.inputs, self.opts = car, inputs, opts
        self.has_lag = opts.lag > 0
        self.has_relax = opts.relaxation > 0
        self.i_lag = 4 if self.has_lag else None
        self.i_relax = 4 + int(self.has_lag) if self.has_relax else None
        self.n_states = 4 + int(self.has_lag) + 4 * int(self.has_relax)
        c = car
        L = c.wheelbase
        fz0f, fz0r = c.static_loads
        self.fz0 = (fz0f, fz0f, fz0r, fz0r)
        self.xw = (c.lf, c.lf, -c.lr, -c.lr)
        self.yw = (c.track / 2, -c.track / 2, c.track / 2, -c.track / 2)
        s = opts.stiffness_scale
        self.cc = (c.c_front * s, c.c_front * s, c.c_rear * s, c.c_rear * s)
        self.mu = c.friction if opts.friction is None else opts.friction
        self.k_long = c.mass * c.cg_height / L / 2.0  # per wheel, times a_x
        h_ra = c.cg_height - c.h_s
        wf, wr = c.lr / L, c.lf / L
        mu_tot = c.mass - c.sprung_mass
        # per unit a_y: non-roll lateral load transfer of each axle [N per m/s^2]
        self.kf_ay = (c.sprung_mass * wf * h_ra + mu_tot * wf * c.wheel_radius) / c.track
        self.kr_ay = (c.sprung_mass * wr * h_ra + mu_tot * wr * c.wheel_radius) / c.track
        self.sf = c.share_front / c.track
        self.sr = (1 - c.share_front) / c.track
        self.mh = c.sprung_mass * c.h_s

    # ------------------------------------------------------------------ core
    def core(self, x, delta_in, vx, ax, F, bank=0.0):
        """Derivatives (list) and auxiliary signals; works on floats (F=_Math) or arrays (F=_Numpy)."""
        c, o = self.car, self.opts
        vy, r, phi, p = x[0], x[1], x[2], x[3]
        d_lag = None
        if self.has_lag:
            dsys = x[self.i_lag]
            d_lag = (delta_in - dsys) / o.lag
        else:
            dsys = delta_in
        # kinematic angle of each wheel's velocity
        theta = [F.atan2(vy + r * self.xw[i], vx - r * self.yw[i]) for i in range(4)]
        roll_mom = c.roll_stiffness * phi + c.roll_damping * p
        dlong = self.k_long * ax
        ay = vx * r
        g_lat = G * F.sin(bank)  # lateral gravity (to the right for bank > 0), per unit mass
        mu = self.mu
        cphi, sphi = F.cos(phi), F.sin(phi)
        mhc = self.mh * cphi
        for _ in range(LOAD_PASSES):
            dff = self.sf * roll_mom + self.kf_ay * (ay + g_lat)
            dfr = self.sr * roll_mom + self.kr_ay * (ay + g_lat)
            fz = (F.floor(self.fz0[0] - dlong - dff), F.floor(self.fz0[1] - dlong + dff),
                  F.floor(self.fz0[2] + dlong - dfr), F.floor(self.fz0[3] + dlong + dfr))
            ref = fz if o.load_sensitive else self.fz0
            C = [self.cc[i] * ref[i] for i in range(4)]
            if self.has_relax:
                al = [x[self.i_relax + i] for i in range(4)]
                fy = [tyre_force(al[i], C[i], fz[i], mu, F.tanh) for i in range(4)]
                dw = dsys - o.compliance * (fy[0] + fy[1])
            else:
                dw = dsys
                if o.compliance > 0:
                    # linear solution, then Newton steps on dw - dsys + k F_front(dw) = 0
                    dw = (dsys + o.compliance * (C[0] * theta[0] + C[1] * theta[1])) / (1 + o.compliance * (C[0] + C[1]))
                    for _n in range(COMPLIANCE_STEPS):
                        g, dg = dw - dsys, 1.0
                        for i in (0, 1):
                            mf = mu * fz[i]
                            th = F.tanh(C[i] * (dw - theta[i]) / mf)
                            g = g + o.compliance * mf * th
                            dg = dg + o.compliance * C[i] * (1 - th * th)
                        dw = dw - g / dg
                al = [dw - theta[0], dw - theta[1], -theta[2], -theta[3]]
                fy = [tyre_force(al[i], C[i], fz[i], mu, F.tanh) for i in range(4)]
            cd, sd = F.cos(dw), F.sin(dw)
            fyb = (fy[0] * cd, fy[1] * cd, fy[2], fy[3])
            fxb = (-fy[0] * sd, -fy[1] * sd)
            sum_fy = fyb[0] + fyb[1] + fyb[2] + fyb[3]
            mz = (self.xw[0] * (fyb[0] + fyb[1]) + self.xw[2] * (fyb[2] + fyb[3])
                  - self.yw[0] * fxb[0] - self.yw[1] * fxb[1])
            R1 = sum_fy - c.mass * vx * r - self.mh * sphi * p * p - c.mass * g_lat
            R3 = mhc * vx * r + self.mh * G * F.sin(phi + bank) - roll_mom
            pdot = ((R3 + mhc * R1 / c.mass + c.ixz * mz / c.izz)
                    / (c.ixx - mhc * mhc / c.mass - c.ixz * c.ixz / c.izz))
            vydot = (R1 + mhc * pdot) / c.mass
            rdot = (mz + c.ixz * pdot) / c.izz
            ay = vydot + vx * r
        xdot = [vydot, rdot, p, pdot]
        if self.has_lag:
            xdot.append(d_lag)
        if self.has_relax:
            kin = [dw - theta[0], dw - theta[1], -theta[2], -theta[3]]
            k = vx / o.relaxation
            xdot.extend(k * (kin[i] - al[i]) for i in range(4))
            slips = al
        else:
            slips = al
        aux = dict(ay=ay, yaw_acc=rdot, roll_acc=pdot, vydot=vydot, delta_wheel=dw, fz=fz, fy=fy, slip=slips,
                   c_alpha=C)
        return xdot, aux

    # ------------------------------------------------------------ interfaces
    def rhs(self, t, x):
        d, vx, ax, bank = self.inputs.scalar(t, self.opts.dead_time)
        xdot, _ = self.core(x.tolist(), d, vx, ax, _Math, bank)
        return xdot

    def signals(self, t, X):
        """True signals at times ``t`` (N,) from states ``X`` (n_states, N)."""
        t = np.asarray(t, dtype=float)
        d, vx, ax, bank = self.inputs.array(t, self.opts.dead_time)
        xdot, aux = self.core([X[i] for i in range(self.n_states)], d, vx, ax, _Numpy, bank)
        steer = np.interp(t, self.inputs.grid, self.inputs.steer)
        vy, r = X[0], X[1]
        return dict(time=t, speed=vx, ax_profile=ax, bank=bank, ax=ax - r * vy, steer=steer, steer_tyre_in=d,
                    vy=vy, yaw_rate=r, roll=X[2], roll_rate=X[3], ay=aux["ay"], yaw_acc=aux["yaw_acc"],
                    roll_acc=aux["roll_acc"], delta_wheel=aux["delta_wheel"],
                    fz=np.array(aux["fz"]), fy=np.array(aux["fy"]), slip=np.array(aux["slip"]),
                    c_alpha=np.array(aux["c_alpha"]), xdot=np.array(xdot))

    def steady_state(self, t: float, guess=None) -> np.ndarray:
        """State with zero derivatives for the (constant) inputs at time ``t``."""
        d, vx, ax, bank = self.inputs.scalar(t, self.opts.dead_time)
        x0 = np.zeros(self.n_states) if guess is None else np.asarray(guess, float)
        if guess is None:
            cf, cr = self.car.axle_stiffness
            L = self.car.wheelbase
            r = vx * d / (L + self.car.understeer_gradient * vx * vx)
            x0[1] = r
            x0[0] = r * (self.car.lr - self.car.mass * self.car.lf * vx * vx / (cr * L))
            if self.has_lag:
                x0[self.i_lag] = d

        def f(x):
            return self.core(x.tolist(), d, vx, ax, _Math, bank)[0]

        xs, info, ier, msg = fsolve(f, x0, full_output=True, xtol=1e-12)
        if ier != 1 and np.max(np.abs(f(xs))) > 1e-9:
            raise RuntimeError(f"refsim: steady state not found ({msg})")
        return xs

    def integrate(self, t0: float, t1: float, x0, rtol: float = 1e-6, max_step: float = 0.05):
        """RK45, ``rtol=1e-6, atol=1e-9``; dense output ``sol.sol(t)``.

        Against RK45 at ``rtol=1e-9, max_step=0.005`` the states of a 30-s steer-steps log differ by
        2e-5 of their peak (the steer ramps take 0.2 s, the sweep ends at 2 Hz: 10 steps a period).

        Integrated in two pieces when the tyres see a steer jump inside ``(t0, t1)``.
        """
        tb = self.inputs.jump + self.opts.dead_time
        pieces = [(t0, tb), (tb, t1)] if t0 < tb < t1 else [(t0, t1)]
        sols, x = [], np.asarray(x0, float)
        for k, (a, b) in enumerate(pieces):
            self.inputs.left = len(pieces) == 2 and k == 0
            try:
                sol = solve_ivp(self.rhs, (a, b), x, method="RK45", rtol=rtol, atol=1e-9, max_step=max_step,
                                dense_output=True)
            finally:
                self.inputs.left = False
            if not sol.success:  # pragma: no cover
                raise RuntimeError(f"refsim: integration failed: {sol.message}")
            sols.append((a, b, sol))
            x = sol.y[:, -1]
        return _Piecewise(sols)


class _Piecewise:
    """Dense output over consecutive pieces (``.sol(t)`` like one solve_ivp result)."""

    def __init__(self, pieces):
        self.pieces = pieces
        self.nfev = sum(p[2].nfev for p in pieces)
        self.success = True

    def sol(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((self.pieces[0][2].y.shape[0], t.size))
        for k, (a, b, s) in enumerate(self.pieces):
            m = (t >= a) if k else np.ones(t.size, bool)
            if k + 1 < len(self.pieces):
                m &= t < b
            if np.any(m):
                out[:, m] = s.sol(t[m])
        return out


def simulate(car: RefCar, inputs: Inputs, t0: float, t1: float, x0=None, opts: Options = Options(),
             times=None, **kw):
    """Integrate from ``t0`` (state ``x0``, default zero; ``"steady"``: steady state at ``t0``) to ``t1``.

    Returns ``(sim, sol, signals)`` with ``signals`` evaluated at ``times`` (default 100 Hz from t0).
    """
    sim = Simulation(car, inputs, opts)
    if x0 is None:
        x0 = np.zeros(sim.n_states)
    elif isinstance(x0, str):
        x0 = sim.steady_state(t0)
    sol = sim.integrate(t0, t1, x0, **kw)
    if times is None:
        times = np.arange(t0, t1 + 1e-9, 0.01)
    return sim, sol, sim.signals(times, sol.sol(times))


def constant_inputs(steer: float, speed: float, t0=-1.0, t1=1.0) -> Inputs:
    """Constant steer and speed (for steady states)."""
    n = int(round((t1 - t0) / 0.01)) + 1
    return Inputs(t0, 0.01, np.full(n, float(steer)), np.full(n, float(speed)), np.zeros(n))


def steady_state(car: RefCar, steer: float, speed: float, opts: Options = Options()) -> dict:
    """Steady-state turn of the true car at a constant steer [rad] and speed [m/s]: the true signals."""
    sim = Simulation(car, constant_inputs(steer, speed), opts)
    xs = sim.steady_state(0.0)
    sig = sim.signals(np.array([0.0]), xs[:, None])
    return {k: (v[..., 0] if isinstance(v, np.ndarray) and v.ndim and v.shape[-1] == 1 else v)
            for k, v in sig.items()}


def linear_gains(car: RefCar, speed: float) -> dict:
    """Classic single-track steady-state gains from the linear-equivalent parameters.

    ``r/delta = v / (L + K v^2)`` with ``K = M/L (l_r/C_af - l_f/C_ar)`` [rad/(m/s^2)] (axle stiffnesses),
    ``a_y/delta = v r/delta``, ``phi/a_y = m_s h_s / (K_phi - m_s g h_s)``.
    """
    L, K = car.wheelbase, car.understeer_gradient
    yaw = speed / (L + K * speed ** 2)
    return {"yaw_rate_per_steer": yaw, "ay_per_steer": speed * yaw,
            "roll_per_ay": car.sprung_mass * car.h_s / (car.roll_stiffness - car.sprung_mass * G * car.h_s)}


def linear_equivalent_yaml(car: RefCar, noise: str = "low") -> str:
    """The diagbench vehicle file (YAML text) of the car's linear range.

    Axle stiffnesses are the two tyres' stiffness at static load; no camber thrust,
    camber or roll steer; no steering dead time or lag; sensors as the logs'.
    """
    cf, cr = car.axle_stiffness
    k = {"low": 1.0, "high": 3.0}[noise]
    lines = [
        f"# linear equivalent of the refsim car {car.name} (tests/refsim); SI unless a unit is written",
        "# Axes: ISO 8855 (x forward, y left, z up; roll positive right side down).",
        f"name: {car.name}",
        "description: linear-equivalent vehicle file of an independent two-track reference simulator",
        f"mass: {car.mass!r}",
        f"sprung_mass: {car.sprung_mass!r}",
        f"roll_arm: {car.h_s!r}",
        f"cg_height: {car.cg_height!r}",
        f"lf: {car.lf!r}",
        f"lr: {car.lr!r}",
        f"track: {car.track!r}",
        f"width: {car.width!r}",
        f"izz: {car.izz!r}",
        f"ixx: {car.ixx!r}",
        f"ixz: {car.ixz!r}",
        f"cornering_stiffness_front: {cf!r}",
        f"cornering_stiffness_rear: {cr!r}",
        f"roll_stiffness: {car.roll_stiffness!r}",
        f"roll_damping: {car.roll_damping!r}",
        "camber_thrust_front: 0.0",
        "camber_per_roll_front: 0.0",
        "roll_steer_rear: 0.0",
        f"friction: {car.friction!r}",
        "tyres:",
        "  stiffness_load_sensitivity: 0.0",
        "  friction_load_sensitivity: 0.0",
        f"  roll_stiffness_front_share: {car.share_front!r}",
        "steering:",
        f"  ratio: {car.steering_ratio!r}",
        "  dead_time: 0.0 s",
        "  time_constant: 0.0 s",
        "  max_angle: 45 deg",
        "  max_rate: 600 deg/s",
        "sensors:",
        f"  ay:       {{noise_std: {0.05 * k:g} m/s^2, bias: 0.0, resolution: 0.01 m/s^2}}",
        f"  yaw_rate: {{noise_std: {0.15 * k:g} deg/s, bias: 0.0, resolution: 0.03 deg/s}}",
        f"  roll_rate: {{noise_std: {0.15 * k:g} deg/s, bias: 0.0, resolution: 0.03 deg/s}}",
    ]
    return "\n".join(lines) + "\n"


def with_friction(car: RefCar, mu: float) -> RefCar:
    return replace(car, friction=mu)
