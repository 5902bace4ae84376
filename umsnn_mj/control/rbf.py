"""The RBF network of eqs (9)-(11): Gaussian basis phi(z), estimate chi_hat = W_hat^T phi(z).

The paper gives neither the node count, nor the centres, nor the widths. Our
default: k = 11 nodes whose centres lie on the diagonal of the input space,
C_i = c_i * [1, ..., 1] with c_i evenly spaced in [-span, span], and one
common width b. The input is z = [q_tilde, qdot_tilde, q_d, qdot_d, qddot_d]
(eq 22), dimension 10 for our two-DOF plants.

Two options widen the layout (both off by default, so the default is the above):

* per-dimension scaling: the basis sees s = (z - offset) / scale instead of z
  (ControllerConfig ``rbf_offset``, ``rbf_scale``); with offset the middle and
  scale the half-range of what z visits, every coordinate of s spans [-1, 1].
  This is a Gaussian with widths b * scale_j per dimension, centred at
  offset + scale * C_i in z.
* ``layout="random"``: centres drawn uniformly in the cube [-span, span]^10 of s
  (a seeded ``np.random.Generator``), instead of on its diagonal.

Why the diagonal alone cannot approximate a general chi(z): with C_i = c_i 1,
||s - C_i||^2 = ||s||^2 - 2 c_i sum_j s_j + 10 c_i^2, so every phi_i, and any
W^T phi, is a function of the two numbers ||s|| and sum_j s_j only, whatever
k, span and b are.
"""

from __future__ import annotations

import numpy as np

Z_DIM = 10
LAYOUTS = ("diagonal", "random")


def diagonal_centres(n_nodes: int, span: float, dim: int = Z_DIM) -> np.ndarray:
    """Centres C_i = c_i * ones(dim), c_i = linspace(-span, span, n_nodes); shape (n_nodes, dim)."""
    c = np.linspace(-span, span, n_nodes) if n_nodes > 1 else np.zeros(1)
    return np.repeat(c[:, None], dim, axis=1)


def random_centres(n_nodes: int, span: float, rng: np.random.Generator, dim: int = Z_DIM) -> np.ndarray:
    """Centres drawn uniformly in [-span, span]^dim from ``rng``; shape (n_nodes, dim)."""
    return rng.uniform(-span, span, size=(n_nodes, dim))


def centres(layout: str, n_nodes: int, span: float, *, seed: int = 0, dim: int = Z_DIM) -> np.ndarray:
    """The centres of ``layout`` ("diagonal" or "random", the latter from default_rng(seed))."""
    if layout == "diagonal":
        return diagonal_centres(n_nodes, span, dim)
    if layout == "random":
        return random_centres(n_nodes, span, np.random.default_rng(seed), dim)
    raise ValueError(f"RBF layout {layout!r}: allowed {', '.join(LAYOUTS)}")


def basis(z: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """phi_i(z) = exp(-||z - C_i||^2 / (2 b^2)), eq (10); shape (n_nodes,)."""
    d = centres - z[None, :]
    return np.exp(-np.sum(d * d, axis=1) / (2.0 * width * width))


def rbf_input(q_tilde, qdot_tilde, q_d, qdot_d, qddot_d) -> np.ndarray:
    """z of eq (22): [q_tilde, qdot_tilde, q_d, qdot_d, qddot_d]."""
    return np.concatenate((q_tilde, qdot_tilde, q_d, qdot_d, qddot_d))


def scaled(z: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """What the basis sees: s = (z - offset) / scale (per dimension; works on (..., 10))."""
    return (z - offset) / scale
