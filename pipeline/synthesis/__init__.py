"""Gain synthesis: the integrated design of Theorems 2 and 3 (``integrated``), the true-loop design that
keeps Delta A (``sound``, by inner convex approximation ``ica`` of the dissipativity certificate
``dissipative``), the separated baseline (``separated``), the findings text, and the synthesis stage
(``stage``). Imports ``lmi``, ``verify``, ``simulation`` and below."""
