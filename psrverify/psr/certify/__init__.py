"""The modular choices and exact certificates behind discovery and equivalence.

- :mod:`.integer_forms`: the exact integer steps, outcome vectors and letter images
  shared by building a PSR and proving it.
- :mod:`.closure`: complete discovery's modular closure, closure certificates and the
  certified rank of D.
- :mod:`.adl_vectors`, :mod:`.adl_rounds`, :mod:`.spans`: ADL's memoised vectors, its
  per-round rank oracle (modular choice, exact certificate) and the span proofs.
- :mod:`.equivalence`, :mod:`.belief_basis`: the forward-space search and its
  certificate, and the no-search proof of a PSR against its POMDP.
"""
