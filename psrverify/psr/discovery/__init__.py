"""The discoveries of a POMDP's core tests: the paper's ADL (:mod:`.adl`, Algorithm 1)
and complete discovery (:mod:`.closure`), each reading top to bottom, with the
certificates they rest on in :mod:`psrverify.psr.certify`."""
