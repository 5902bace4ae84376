"""umsnn-mj: the adaptive NN tracking controller for underactuated systems, in MuJoCo.

Reproduces "Adaptive neural network tracking control for underactuated systems
with matched and mismatched disturbances" (Nonlinear Dynamics, 2019) on two
MJCF plants: a two-link arm with a passive elbow (Sec. 4.1) and a
pendulum-driven cart on a floor with Coulomb friction (Sec. 4.2).
"""

__version__ = "0.1.0"
