"""A user's law, written outside the package: collocated sliding-mode control.

The driven joint q_c is partially feedback-linearised through the nominal model (Spong's
collocated linearisation), and the linearised joint is driven onto a sliding surface with a
boundary layer:

    s   = qdot_tilde_c + lam q_tilde_c                              (sliding variable)
    v   = qddot_d,c - lam qdot_tilde_c - k sat(s / phi)             (sliding-mode acceleration)
    tau = (D_cc - D_cn D_nc / D_nn) v + h_c - D_cn h_n / D_nn        (collocated linearisation)

with D, h = C qdot + G + K q + F(qdot) of the *nominal* model (what the law may know) and
sat() the unit saturation. On the nominal plant qddot_c = v, so s decays to the layer |s| <=
phi in finite time whenever k exceeds the model error; inside it, s -> 0 exponentially at
rate k / phi, and q_tilde_c then at rate lam. The passive joint follows its zero dynamics.

References:
  M. W. Spong, "Partial feedback linearization of underactuated mechanical systems",
  Proc. IEEE/RSJ IROS, 1994, pp. 314-321 (the collocated linearisation).
  J.-J. E. Slotine and W. Li, "Applied Nonlinear Control", Prentice Hall, 1991, Sec. 7.1-7.2
  (sliding surfaces, the boundary layer sat(s / phi)).

Run it as any built-in law, from anywhere:

    umsnn-mj run manipulator --law examples/laws/sliding_mode.py:SlidingMode --set law.k=20
    umsnn-mj robustness manipulator --quick --laws adaptive-nn,examples/laws/sliding_mode.py:SlidingMode

or from Python: ``umsnn_mj.simulate("manipulator", law=SlidingMode)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import umsnn_mj


class SlidingMode(umsnn_mj.Controller):
    """Collocated sliding-mode control with a boundary layer (see the module docstring)."""

    name = "sliding-mode"
    diagnostics_keys = ("/errors/delta",)  # the sliding variable s, logged where delta_c goes

    @dataclass(frozen=True)
    class Params:
        lam: float = 10.0  # 1/s, slope of the sliding surface s = qdot_tilde_c + lam q_tilde_c
        k: float = 20.0  # rad/s^2, switching gain (exceeds the acceleration the model misses)
        phi: float = 0.05  # rad/s, boundary-layer width of sat(s / phi)

        def __post_init__(self):
            for name in ("lam", "k", "phi"):
                if not getattr(self, name) > 0:
                    raise ValueError(f"{name} = {getattr(self, name)!r}: must be > 0")

    def step(self, t, q, qdot, ref):
        p = self.params
        e = q[0] - ref.q_d[0]
        de = qdot[0] - ref.qdot_d[0]
        s = de + p.lam * e
        sat = max(-1.0, min(1.0, s / p.phi))
        v = ref.qddot_d[0] - p.lam * de - p.k * sat
        D, h = self.plant.terms(q, qdot)  # the nominal D(q) and h = C qdot + G + K q + F(qdot)
        self._s = s
        return float((D[0, 0] - D[0, 1] * D[1, 0] / D[1, 1]) * v + h[0] - D[0, 1] * h[1] / D[1, 1])

    def diagnostics(self):
        return {"/errors/delta": (self._s, 0.0)}
