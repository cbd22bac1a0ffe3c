"""Another tool's learner on the same samples: scikit-splearn's spectral learner (Arrivault,
Benielli, Denis and Eyraud, "Sp2Learn: a toolbox for the spectral learning of weighted
automata", ICGI 2016), as a peer of :mod:`psrverify.psr.learning`.

scikit-splearn learns a weighted automaton over letter sequences from a sample of strings. Our
trajectories are strings over the letters ``a·|O| + o``; with ``version="prefix"`` it estimates
the prefix probabilities ``P_data(w Σ*) = |A|^-|w| f(w)`` (uniform policy) and returns the
automaton converted to string probabilities, which :meth:`Automaton.transformation
<splearn.automaton.Automaton.transformation>` turns back into the prefix automaton
``(α, A_σ, β)``. As a PSR of ``f``: ``initial = α``, ``M_σ = |A| A_σ``, ``m_σ = |A| A_σ β``.

scikit-splearn 1.2.1 (2018, the last release) uses ``numpy.float_``, which NumPy 2.0 removed;
:func:`splearn_available` adds that one alias (``numpy.float64``) before importing it, and says
so. It is an optional extra (``pip install "psrverify[peers]"``).
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

from psrverify.errors import PsrVerifyError
from psrverify.psr.learning import Samples
from psrverify.psr.model import FloatPSR

__all__ = ["SPLEARN_NOTE", "MAX_PEER_BYTES", "splearn_available", "splearn_bytes", "splearn_spectral"]

#: The most memory scikit-splearn's dense Hankel blocks may take (a larger one is not run: its
#: sparse mode uses ARPACK with a random start vector, so its results would not repeat).
MAX_PEER_BYTES = 1 << 30

SPLEARN_NOTE = "scikit-splearn 1.2.1 needs numpy.float_ (removed in NumPy 2.0): the alias numpy.float64 is added before import"


def _import() -> Any:
    if not hasattr(np, "float_"):
        np.float_ = np.float64  # type: ignore[attr-defined]  # scikit-splearn 1.2.1 predates NumPy 2
    import splearn
    from splearn.datasets.base import load_data_sample

    return splearn, load_data_sample


def splearn_available() -> bool:
    """Whether scikit-splearn imports (with the NumPy 2 alias of the module docstring)."""
    try:
        _import()
    except ImportError:
        return False
    return True


def splearn_bytes(letters: int, basis_length: int) -> int:
    """Memory of scikit-splearn's dense Hankel blocks: |Σ| + 1 blocks of (words up to the basis
    length)^2 float64 entries (its partial Hankel keeps every word of those lengths)."""
    words = sum(letters**k for k in range(basis_length + 1))
    return (letters + 1) * words * words * 8


def splearn_spectral(samples: Samples, rank: int, basis_length: int, name: str = "splearn") -> FloatPSR:
    """scikit-splearn's spectral learner (prefix Hankel, rows and columns the words of length
    ``<= basis_length``, full SVD) on ``samples``, as a float PSR of ``f``."""
    try:
        splearn, load_data_sample = _import()
    except ImportError:
        raise PsrVerifyError(
            "the scikit-splearn peer is not installed: pip install 'psrverify[peers]' (scikit-splearn 1.2.1)", where="--peer"
        ) from None
    need = splearn_bytes(samples.n_actions * samples.n_observations, basis_length)
    if need > MAX_PEER_BYTES:
        raise PsrVerifyError(
            f"scikit-splearn's dense Hankel blocks would take {need / 2**30:.1f} GiB (more than {MAX_PEER_BYTES >> 30} GiB) "
            "for this alphabet and basis length",
            where="--peer",
        )
    letters = samples.letters
    with tempfile.TemporaryDirectory(prefix="psrverify-splearn-") as folder:
        path = os.path.join(folder, "sample.txt")  # its reader takes a file (PAutomaC format)
        with open(path, "w", encoding="ascii") as f:
            f.write(f"{letters.shape[0]} {samples.n_actions * samples.n_observations}\n")
            for row in letters:
                f.write(f"{row.size} " + " ".join(str(int(x)) for x in row) + "\n")
        data = load_data_sample(path)
    learner = splearn.Spectral(rank=rank, lrows=basis_length, lcolumns=basis_length, version="prefix", partial=True,
                               sparse=False, full_svd_calculation=True, mode_quiet=True)
    learner.fit(data.data)
    prefix = learner.automaton.transformation(source="classic", target="prefix")
    n_a, n_o = samples.n_actions, samples.n_observations
    trans = np.array([np.asarray(t, dtype=np.float64) for t in prefix.transitions]) * n_a
    final = np.asarray(prefix.final, dtype=np.float64)
    r = trans.shape[1]
    return FloatPSR(
        name=name,
        M=trans.reshape(n_a, n_o, r, r),
        m=(trans @ final).reshape(n_a, n_o, r),
        initial=np.asarray(prefix.initial, dtype=np.float64),
    )
