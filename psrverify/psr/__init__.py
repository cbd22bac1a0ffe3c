"""Exact linear PSRs: the value types (:mod:`~psrverify.psr.model`), building one from a
POMDP (:mod:`~psrverify.psr.build`), saving it (:mod:`~psrverify.psr.io`), the
discoveries (:mod:`~psrverify.psr.discovery`: the paper's ADL and complete discovery),
equivalence (:mod:`~psrverify.psr.automaton`, :mod:`~psrverify.psr.equivalence`), equivalence up to
an action/observation mapping (:mod:`~psrverify.psr.mapping`, :mod:`~psrverify.psr.invariants`) and the
exact certificates behind them (:mod:`~psrverify.psr.certify`).

The main names (``LinearPSR``, ``FloatPSR``, ``build_psr``, ``discover``, ...) are
re-exported lazily by :mod:`psrverify` itself; importing this package loads nothing, so
that the value types are read without the discoveries.
"""
