"""Exact POMDPs: the model, the belief filter, P(test | history), a float mirror, a simulator.

One module per concept: :mod:`~psrverify.pomdp.model` (the :class:`POMDP` value type,
validated when built, its fingerprint, :func:`float_mirror` and :func:`from_arrays`),
:mod:`~psrverify.pomdp.base` (the shared type aliases), :mod:`~psrverify.pomdp.sparse`
(:class:`SparseRows` storage), :mod:`~psrverify.pomdp.validate` (the row and name checks),
:mod:`~psrverify.pomdp.steps` (the step matrices, exact and as integers),
:mod:`~psrverify.pomdp.floats` (:class:`FloatPOMDP`, the float mirror with the one
simulation core) and :mod:`~psrverify.pomdp.simulate`.
"""

from psrverify.pomdp.base import Encoded as Encoded
from psrverify.pomdp.base import Pairs as Pairs
from psrverify.pomdp.floats import FloatPOMDP as FloatPOMDP
from psrverify.pomdp.model import DENSE_FLOAT_LIMIT as DENSE_FLOAT_LIMIT
from psrverify.pomdp.model import POMDP as POMDP
from psrverify.pomdp.model import float_mirror as float_mirror
from psrverify.pomdp.model import from_arrays as from_arrays
from psrverify.pomdp.simulate import Trajectory as Trajectory
from psrverify.pomdp.simulate import simulate as simulate
from psrverify.pomdp.sparse import SparseRows as SparseRows

__all__ = [
    "POMDP",
    "SparseRows",
    "Pairs",
    "FloatPOMDP",
    "float_mirror",
    "DENSE_FLOAT_LIMIT",
    "Encoded",
    "Trajectory",
    "simulate",
    "from_arrays",
]
