"""The claims ledger: every checkable claim of the paper (``claims``), each judged by a reading stated
before measuring (``claim_checks``), in one vocabulary (``protocol``). Imports ``studies`` and below."""
