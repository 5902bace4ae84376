"""The one stick-slip integrator (x_d and the cross-check): closed forms, an event-based oracle,
its order, and that chunks carry its state exactly."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from umsnn_mj.plants import stick_slip as ss
from umsnn_mj.plants.vibro_cart import VibroCartParams, drive_force, normal_force
from umsnn_mj.sim.reference import CartReferenceConfig, theta_reference

MASS = 0.638


def run(t, P, F, x0=0.0, v0=0.0, fv=0.0):
    t = np.asarray(t, dtype=float)
    P = np.broadcast_to(np.asarray(P, dtype=float), t.shape).copy()
    F = np.broadcast_to(np.asarray(F, dtype=float), t.shape).copy()
    x, v, a = np.empty(len(t)), np.empty(len(t)), np.empty(len(t))
    xe, ve, slips = ss.stick_slip_run(x0, v0, t, P, F, MASS, fv, x, v, a)
    return x, v, a, slips


def test_constant_force_above_the_limit_from_rest():
    t = np.linspace(0.0, 1.0, 11)
    x, v, a, slips = run(t, 0.2, 0.05)
    acc = 0.15 / MASS
    np.testing.assert_allclose(x, 0.5 * acc * t**2, rtol=1e-14, atol=1e-17)  # exact: forcing is linear
    np.testing.assert_allclose(a, acc, rtol=1e-15)
    assert slips == 1


def test_ramp_breaks_away_inside_a_step_exactly():
    """P = k t, F const: the cart breaks away at t* = F/k (inside a coarse step) and then
    x = k (t - t*)^3 / (6 M): exact, wherever the switch falls in the step."""
    k, F = 0.4, 0.05
    t = np.linspace(0.0, 1.0, 8)  # t* = 0.125 lies inside the first step
    x, v, _, slips = run(t, k * t, F)
    ts = F / k
    tt = np.clip(t - ts, 0.0, None)
    np.testing.assert_allclose(x, k * tt**3 / (6 * MASS), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(v, k * tt**2 / (2 * MASS), rtol=1e-12, atol=1e-18)
    assert slips == 1


def test_sliding_cart_stops_and_sticks_inside_a_step():
    """No drive: from v0 the cart stops at v0^2 M / (2 F) after v0 M / F and stays there."""
    v0, F = 0.3, 0.0625
    t = np.linspace(0.0, 5.0, 6)  # stops at 3.06 s, inside the fourth step
    x, v, a, slips = run(t, 0.0, F, v0=v0)
    stop = v0 * MASS / F
    xe = v0**2 * MASS / (2 * F)
    expect = np.where(t < stop, v0 * t - 0.5 * F / MASS * t**2, xe)
    np.testing.assert_allclose(x, expect, rtol=1e-14)
    assert v[-1] == 0.0 and a[-1] == 0.0 and slips == 0


def test_reversal_inside_a_step():
    """Sliding forward against a constant P < -F: the cart stops at t_r = v0 M / (|P| + F)
    and slides back at once with acceleration (P + F) / M."""
    v0, P, F = 0.1, -0.2, 0.05
    t = np.linspace(0.0, 1.0, 5)
    x, v, _, slips = run(t, P, F, v0=v0)
    tr = v0 * MASS / (-P + F)
    xr = v0 * tr - 0.5 * (-P + F) / MASS * tr**2
    back = (P + F) / MASS
    tt = np.clip(t - tr, 0.0, None)
    expect = np.where(t < tr, v0 * t - 0.5 * (-P + F) / MASS * t**2, xr + 0.5 * back * tt**2)
    np.testing.assert_allclose(x, expect, rtol=1e-13)
    assert slips == 1  # the reversal starts a slide


def test_sticks_exactly_below_the_limit():
    t = np.linspace(0.0, 2.0, 2001)
    x, v, a, slips = run(t, 0.06 * np.sin(7 * t), 0.0625)
    assert np.all(x == 0.0) and np.all(v == 0.0) and np.all(a == 0.0) and slips == 0


def _oracle(motion, p, T, *, dynamic=True):
    """Event-based DOP853 (tight tolerances) for the same model: a plain reference."""
    Mt = p.M + p.m

    def P(t):
        return float(drive_force(*motion(t), p))

    def F(t):
        return p.mu * max(float(normal_force(*motion(t), p)), 0.0) if dynamic else p.coulomb_force

    t, x, v, s = 0.0, 0.0, 0.0, 0.0
    while t < T:
        if s == 0.0:

            def ev(tt, yy):
                return abs(P(tt)) - F(tt)

            ev.terminal, ev.direction = True, 1.0
            sol = solve_ivp(lambda tt, yy: [0.0], (t, T), [0.0], events=ev, max_step=2e-3, rtol=1e-11, atol=1e-14)
            t = float(sol.t[-1])
            s = float(np.sign(P(t))) if sol.status == 1 else 0.0
        else:

            def ev(tt, yy):
                return yy[1]

            ev.terminal, ev.direction = True, -s
            sol = solve_ivp(
                lambda tt, yy, s=s: [yy[1], (P(tt) - s * F(tt)) / Mt],
                (t, T),
                [x, v],
                method="DOP853",
                events=ev,
                max_step=2e-3,
                rtol=1e-11,
                atol=1e-14,
            )
            t, x, v = float(sol.t[-1]), float(sol.y[0, -1]), float(sol.y[1, -1])
            if sol.status == 1:
                v = 0.0
                s = float(np.sign(P(t))) if abs(P(t)) > F(t) else 0.0
    return x


class _Ref:
    def __init__(self, c):
        self.c = c

    def __call__(self, t):
        th, d, dd = theta_reference(np.array([t]), np.pi / 3, self.c)
        return th[0], d[0], dd[0]


@pytest.mark.slow
def test_matches_an_event_based_oracle_with_order_two():
    """The default cycle (forward slide, reversal, backward slide, stop): against event-based
    DOP853 the error falls as h^2 (forcing linear within a step): measured 5.8e-8 relative at
    h = 1e-4 s (2.3e-9 at the runner's 2e-5 s)."""
    p = VibroCartParams(a2=0.0)
    c = CartReferenceConfig()
    T = c.period
    ref = _oracle(_Ref(c), p, T)
    errs = []
    for h in (4e-4, 2e-4, 1e-4):
        t = np.arange(int(round(T / h)) + 1) * h
        x, _, _, slips = ss.integrate(t, *theta_reference(t, np.pi / 3, c), p, normal="dynamic")
        errs.append(abs(x[-1] - ref))
    assert slips == 2  # the breakaway and the reversal
    assert errs[-1] < 1e-7 * abs(ref)  # C h^2 with C measured 5.8e-8 / (1e-4 s)^2; ~2x margin
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), orders  # second order (measured 2.0)


def test_chunks_carry_the_state_exactly():
    """The streaming contract: consecutive chunks from the returned (x, v) give the same bits."""
    p = VibroCartParams(a2=0.0)
    c = CartReferenceConfig()
    t = np.arange(330001) * 2e-5
    P, F = ss.forcing(*theta_reference(t, np.pi / 3, c), p, normal="dynamic")
    whole = [np.empty(len(t)) for _ in range(3)]
    ss.stick_slip_run(0.0, 0.0, t, P, F, p.M + p.m, 0.0, *whole)
    x, v = 0.0, 0.0
    cuts = [0, 1, 7, 248250, 250000, 283001, 330001]  # inside the slide, at a reversal, ...
    parts = [[], [], []]
    for a, b in zip(cuts[:-1], cuts[1:]):
        lo = max(a - 1, 0)  # each chunk starts at the previous chunk's last point
        out = [np.empty(b - lo) for _ in range(3)]
        x, v, _ = ss.stick_slip_run(x, v, t[lo:b], P[lo:b], F[lo:b], p.M + p.m, 0.0, *out)
        for k in range(3):
            parts[k].append(out[k][a - lo :])
    for k in range(3):
        np.testing.assert_array_equal(np.concatenate(parts[k]), whole[k])


def test_bad_normal_force_reading_is_rejected():
    from umsnn_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="allowed dynamic, static"):
        ss.forcing(0.0, 0.0, 0.0, VibroCartParams(), normal="contact")
