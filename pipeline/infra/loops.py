"""Which loop a certificate is of: the vocabulary of every certificate's and design table's ``certified_loop``.

"Certified" is a word about the loop that runs, Eq. (14) with Delta A in both equations; a certificate of
anything less says which loop it is of (``lmi.variants.CERTIFIED_LOOPS``, ``lmi.variants.loop_class``).
"""
from __future__ import annotations

#: The ``certified_loop`` values of a certificate of the paper's plant: ``true_loop`` (stability and the
#: H-infinity bound) and ``true_loop_strips`` (those and every region reading of Theorem 3's strips,
#: ``pipeline.verify.regions``). Only these make a design certified.
TRUE_LOOPS = ("true_loop", "true_loop_strips")
#: The values of the design tables' ``certified_loop`` column, in the order the report counts them:
#: the two true loops, ``per_area`` (the separated baseline: each area alone), ``simplified_loop`` (a
#: paper-LMI variant: Eq. (14) without some Delta A term), ``none`` (no certificate that holds; the
#: printed gains: audited, not certified).
LOOP_CLASSES = ("true_loop", "true_loop_strips", "per_area", "simplified_loop", "none")
