"""The RBF network of eqs (9)-(11): Gaussian basis phi(z), estimate chi_hat = W_hat^T phi(z).

The paper gives neither the node count, nor the centres, nor the widths. Our
default: k = 11 nodes whose centres lie on the diagonal of the input space,
C_i = c_i * [1, ..., 1] with c_i evenly spaced in [-span, span], and one
common width b. The input is z = [q_tilde, qdot_tilde, q_d, qdot_d, qddot_d]
(eq 22), dimension 10 for our two-DOF plants.
"""

from __future__ import annotations

import numpy as np

Z_DIM = 10


def diagonal_centres(n_nodes: int, span: float, dim: int = Z_DIM) -> np.ndarray:
    """Centres C_i = c_i * ones(dim), c_i = linspace(-span, span, n_nodes); shape (n_nodes, dim)."""
    c = np.linspace(-span, span, n_nodes) if n_nodes > 1 else np.zeros(1)
    return np.repeat(c[:, None], dim, axis=1)


def basis(z: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """phi_i(z) = exp(-||z - C_i||^2 / (2 b^2)), eq (10); shape (n_nodes,)."""
    d = centres - z[None, :]
    return np.exp(-np.sum(d * d, axis=1) / (2.0 * width * width))


def rbf_input(q_tilde, qdot_tilde, q_d, qdot_d, qddot_d) -> np.ndarray:
    """z of eq (22): [q_tilde, qdot_tilde, q_d, qdot_d, qddot_d]."""
    return np.concatenate((q_tilde, qdot_tilde, q_d, qdot_d, qddot_d))
