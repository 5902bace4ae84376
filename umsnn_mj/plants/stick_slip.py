"""The cart row of eq (52) with dry friction under a prescribed pendulum motion: one integrator.

    (M + m) x_ddot = P(t) - f - fv x_dot,   P = drive_force(theta, theta_dot, theta_ddot)

with Coulomb friction and stiction: while x_dot = 0 the cart sticks as long as
|P| <= F(t) = mu max(N(t), 0); while it slides, f = F(t) sgn(x_dot). N(t) is
``normal_force`` (the pendulum's motion loads and unloads the floor) or the static
(M + m) g.

**The scheme.** The forcing P and F are sampled on a time grid and taken linear
within each step. For that piecewise-linear forcing the motion is solved exactly:
while sliding, x_ddot is linear in time, so x_dot is a quadratic and x a cubic,
and the time where x_dot returns to 0 is a root of that quadratic; while stuck,
the time where |P| reaches F is a root of a linear function. A step may hold
several such events (stick -> slip -> stick ...); each is found exactly and the
rest of the step continues in the new mode. The only approximation is the
linear interpolation of the forcing: the error is O(h^2), with no error from where a
switch falls in a step (against event-based DOP853 on the default cycle, 2.3e-9 of the
travel at h = 2e-5 s; tests/test_stick_slip.py).
The viscous term fv x_dot (default 0) is held at its value at the start of each
piece (first order in fv h / (M + m)).

**Streaming.** :func:`stick_slip_run` carries the state (x, x_dot) explicitly:
integrating [t0, t1] and then [t1, t2] from the returned state gives the same
bits as integrating [t0, t2] at once, as long as the forcing samples are the same.
It is compiled with numba: 10-20 ns per step, about 0.13 us per step with theta_d and the
forcing evaluated in 10k-step chunks.

It serves both the cart's reference x_d (:mod:`umsnn_mj.sim.reference`) and the
cross-check's analytic reference for the contact cart's travel
(:mod:`umsnn_mj.crosscheck.friction`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from umsnn_mj.plants import vibro_cart as cart

MAX_EVENTS = 8  # mode switches handled inside one step (a 2e-5 s step holds at most one or two)


@njit(cache=True)
def _first_nonpositive(c, b, a, rem):
    """Smallest s in (0, rem] with c + b s + a s^2 <= 0, given the value is >= 0 just after 0;
    -1.0 if none. ``c >= 0``."""
    if c == 0.0:
        # starts at 0: it moves ahead if b > 0 (or b == 0 and a > 0); its return is -b/a
        if b > 0.0 or (b == 0.0 and a > 0.0):
            if a < 0.0:
                s = -b / a
                return s if s <= rem else -1.0
            return -1.0
        return 0.0  # it does not move ahead at all
    if a == 0.0:
        if b < 0.0:
            s = -c / b
            return s if s <= rem else -1.0
        return -1.0
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return -1.0  # never reaches 0 (a > 0 and no real root)
    sq = np.sqrt(disc)
    # numerically stable roots of a s^2 + b s + c
    qq = -0.5 * (b + sq) if b >= 0.0 else -0.5 * (b - sq)
    r1 = qq / a
    r2 = c / qq if qq != 0.0 else r1
    lo, hi = (r1, r2) if r1 < r2 else (r2, r1)
    if lo > 0.0:
        s = lo
    elif hi > 0.0:
        s = hi
    else:
        return -1.0
    return s if s <= rem else -1.0


@njit(cache=True)
def stick_slip_step(x, v, P0, F0, P1, F1, h, mass, fv):
    """One step of length h from (x, v) with P, F linear from (P0, F0) to (P1, F1).

    Returns (x, v, n_slides): the slides started in the step (from sticking, or by reversing
    through x_dot = 0)."""
    dP = (P1 - P0) / h
    dF = (F1 - F0) / h
    tau = 0.0
    breaks = 0
    for _ in range(MAX_EVENTS):
        rem = h - tau
        if rem <= 0.0:
            break
        Pa = P0 + dP * tau
        Fa = F0 + dF * tau
        if v == 0.0:
            # stuck: the first time |P| exceeds F, i.e. P - F > 0 or -P - F > 0 (each linear)
            on_limit = False
            if Pa > Fa:
                s = 1.0
            elif -Pa > Fa:
                s = -1.0
            else:
                best, s = rem + 1.0, 0.0
                dg = dP - dF
                if dg > 0.0:
                    r = -(Pa - Fa) / dg
                    if r < best:
                        best, s = r, 1.0
                dg = -dP - dF
                if dg > 0.0:
                    r = -(-Pa - Fa) / dg
                    if r < best:
                        best, s = r, -1.0
                if best >= rem:
                    break  # stuck for the rest of the step
                tau += best
                rem = h - tau
                Pa = P0 + dP * tau
                Fa = F0 + dF * tau
                on_limit = True  # |P| = F here: the slide starts from zero acceleration
            breaks += 1
            a0 = 0.0 if on_limit else (Pa - s * Fa) / mass
        else:
            s = 1.0 if v > 0.0 else -1.0
            a0 = (Pa - s * Fa - fv * v) / mass
        # sliding in direction s from (x, v): a(t) = a0 + k t, v a quadratic, x a cubic
        k = (dP - s * dF) / mass
        hit = _first_nonpositive(s * v, s * a0, 0.5 * s * k, rem)
        if hit == 0.0:
            break  # the forcing only touches the limit (round-off): stuck for the rest
        dt = rem if hit < 0.0 else hit
        x += v * dt + 0.5 * a0 * dt * dt + k * dt * dt * dt / 6.0
        tau += dt
        if hit < 0.0:
            v += a0 * dt + 0.5 * k * dt * dt
            if s * v < 0.0:
                v = 0.0  # round-off past a root the search did not see
            break
        v = 0.0  # the slide ends exactly here; stick or reverse is decided at the loop's top
    return x, v, breaks


@njit(cache=True)
def accel_at(v, P, F, mass, fv):
    """x_ddot at a grid point, right-sided (the mode that the cart is in just after it)."""
    if v != 0.0:
        s = 1.0 if v > 0.0 else -1.0
        return (P - s * F - fv * v) / mass
    if P > F:
        return (P - F) / mass
    if -P > F:
        return (P + F) / mass
    return 0.0


@njit(cache=True)
def stick_slip_run(x, v, t, P, F, mass, fv, out_x, out_v, out_a):
    """Integrate over the grid t[0..n-1] with forcing samples P, F there, from (x, v) at t[0].

    Fills out_x, out_v, out_a (length n; out_a right-sided at each point) and returns
    (x, v, slides started) at t[n-1]; (x, v) is the state to carry into the next chunk."""
    n = len(t)
    breaks = 0
    out_x[0], out_v[0] = x, v
    out_a[0] = accel_at(v, P[0], F[0], mass, fv)
    for i in range(n - 1):
        x, v, b = stick_slip_step(x, v, P[i], F[i], P[i + 1], F[i + 1], t[i + 1] - t[i], mass, fv)
        breaks += b
        out_x[i + 1], out_v[i + 1] = x, v
        out_a[i + 1] = accel_at(v, P[i + 1], F[i + 1], mass, fv)
    return x, v, breaks


def forcing(theta, theta_dot, theta_ddot, p: cart.VibroCartParams, *, normal: str = "dynamic", extra=0.0):
    """Drive P (plus ``extra``, e.g. -tau_dn) and friction limit F = mu max(N, 0), arrays or scalars.

    normal = "dynamic": N from :func:`~umsnn_mj.plants.vibro_cart.normal_force`; "static": (M + m) g.
    """
    P = cart.drive_force(theta, theta_dot, theta_ddot, p) + extra
    if normal == "static":
        F = np.full_like(np.asarray(P, dtype=float), p.coulomb_force)
    elif normal == "dynamic":
        F = p.mu * np.maximum(cart.normal_force(theta, theta_dot, theta_ddot, p), 0.0)
    else:
        from umsnn_mj.errors import ConfigError

        raise ConfigError(f"normal = {normal!r}: allowed dynamic, static")
    return np.asarray(P, dtype=float), np.asarray(F, dtype=float)


def integrate(
    t, theta, theta_dot, theta_ddot, p: cart.VibroCartParams, *, x0=0.0, v0=0.0, normal: str = "dynamic", extra=0.0
):
    """x, x_dot, x_ddot on the grid t and the number of slides started, for a prescribed theta(t)."""
    t = np.ascontiguousarray(t, dtype=float)
    P, F = forcing(theta, theta_dot, theta_ddot, p, normal=normal, extra=extra)
    P = np.ascontiguousarray(np.broadcast_to(P, t.shape), dtype=float)
    F = np.ascontiguousarray(np.broadcast_to(F, t.shape), dtype=float)
    n = len(t)
    x, v, a = np.empty(n), np.empty(n), np.empty(n)
    _, _, breaks = stick_slip_run(float(x0), float(v0), t, P, F, p.M + p.m, p.fv_cart, x, v, a)
    return x, v, a, int(breaks)
