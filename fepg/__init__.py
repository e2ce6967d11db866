"""fepg: continuous-time stochastic control and policy search.

Layers (each imports only those above it): :mod:`fepg.sde` (jump diffusions and
integrators), :mod:`fepg.primitives` (movement primitives as SDEs),
:mod:`fepg.gradients` (policy-gradient estimators).
"""

__version__ = "0.1.0"
