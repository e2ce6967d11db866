"""Controlled jump diffusions, their noise, and batched integrators.

``dx = F(t, x, u) dt + C(t, x) dw + h(t, x, marks) dP`` for K paths at once,
keeping every Brownian increment and Poisson event. This layer
imports no other part of fepg; its :mod:`fepg.sde.checks` holds the argument checks
every layer shares, :mod:`fepg.sde.files` the atomic, tagged ``.npz`` files every writer
uses, :mod:`fepg.sde.executors` the running of chunks of work on any
``concurrent.futures`` executor (``simulate(..., executor=...)``), and
:mod:`fepg.sde.examples` ready-made models.
"""

from ._levy import iterated_ito_integrals, levy_area_terms
from ._model import Dimensions, JumpDiffusion, PoissonJumps
from ._noise import BLOCK_PATHS, JumpEvents, Noise, SeedLike, draw_brownian_increments, root_seed
from ._paths import Paths
from ._schemes import SCHEMES, SRI2, Euler, JumpAdaptedEuler, Milstein, Scheme
from ._simulate import Step, simulate
from ._step_checks import NonFiniteError
from .executors import ExecutorError
from .files import FileFormatError

__all__ = [
    "BLOCK_PATHS",
    "SCHEMES",
    "SRI2",
    "Dimensions",
    "Euler",
    "ExecutorError",
    "FileFormatError",
    "JumpAdaptedEuler",
    "JumpDiffusion",
    "JumpEvents",
    "Milstein",
    "Noise",
    "NonFiniteError",
    "Paths",
    "PoissonJumps",
    "Scheme",
    "SeedLike",
    "Step",
    "draw_brownian_increments",
    "iterated_ito_integrals",
    "levy_area_terms",
    "root_seed",
    "simulate",
]
