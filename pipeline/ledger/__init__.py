"""The claims ledger: every checkable claim of the paper (``claims``), each judged by a reading stated
before measuring (``tables`` and the ``checks_*`` modules, by topic), in one vocabulary (``protocol``).
Imports ``studies`` and below."""
