"""Verification of a design on the true loop, Eq. (14): H-infinity norms (``hinf``), eigenvalues against
the strips (``eigen``), the audit of the printed gains (``audit``), the verification table
(``verification``), the per-case verification stage (``readings``) and gain comparison (``gaindiff``).
Independent of the LMI code: imports only ``model`` and below."""
