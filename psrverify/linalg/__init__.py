"""Exact linear algebra behind one front, :class:`ExactMatrix`, and the backends it
stands on: flint (:mod:`.flintmat`), the reference sympy and Fraction backends
(:mod:`.reference`), modular residues with the echelon bases that choose rows fast
(:mod:`.modular`), sparse integers (:mod:`.sparse`) and float64 (:mod:`.floats`).

Other modules import from here only, and use an exact matrix only through
:class:`ExactMatrix` and the backend matrix's arithmetic operators (see :mod:`.matrix`).
"""

from psrverify.linalg.flintmat import fraction_of as fraction_of
from psrverify.linalg.flintmat import rational as rational
from psrverify.linalg.floats import float_rank as float_rank
from psrverify.linalg.floats import float_tolerance as float_tolerance
from psrverify.linalg.matrix import BACKENDS as BACKENDS
from psrverify.linalg.matrix import ExactMatrix as ExactMatrix
from psrverify.linalg.matrix import IntegerMatrix as IntegerMatrix
from psrverify.linalg.matrix import Rational as Rational
from psrverify.linalg.matrix import RationalMatrix as RationalMatrix
from psrverify.linalg.modular import PRIME as PRIME
from psrverify.linalg.modular import SMALL_PRIMES as SMALL_PRIMES
from psrverify.linalg.modular import BlockEchelonMod as BlockEchelonMod
from psrverify.linalg.modular import EchelonMod as EchelonMod
from psrverify.linalg.modular import SparseBlockEchelonMod as SparseBlockEchelonMod
from psrverify.linalg.modular import matmul_mod_p as matmul_mod_p
from psrverify.linalg.modular import mod_p_vector as mod_p_vector
from psrverify.linalg.modular import pivots_mod_p as pivots_mod_p
from psrverify.linalg.modular import primes_below as primes_below
from psrverify.linalg.modular import product_mod_p as product_mod_p
from psrverify.linalg.modular import sparse_mod_p as sparse_mod_p
from psrverify.linalg.modular import sparse_residues as sparse_residues
from psrverify.linalg.sparse import SparseInteger as SparseInteger

__all__ = [
    "BACKENDS",
    "PRIME",
    "SMALL_PRIMES",
    "BlockEchelonMod",
    "EchelonMod",
    "ExactMatrix",
    "IntegerMatrix",
    "Rational",
    "RationalMatrix",
    "SparseBlockEchelonMod",
    "SparseInteger",
    "float_rank",
    "float_tolerance",
    "fraction_of",
    "matmul_mod_p",
    "mod_p_vector",
    "pivots_mod_p",
    "primes_below",
    "product_mod_p",
    "rational",
    "sparse_mod_p",
    "sparse_residues",
]
