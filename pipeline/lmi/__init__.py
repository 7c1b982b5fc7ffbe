"""The LMI engine: Theorem 2's Omega, Eq. (22), and Theorem 3's strips, Eqs. (27)-(29), as conic
programs (``spec``, ``variants``, ``omega``, ``scaling``, ``objectives``, ``conic``), the SDP backend
(``sdp``), the numpy re-check of a solved certificate at its margin (``recheck``), the solve driver
(``solve``) and the design rule (``rule``). Imports only ``model`` and below."""
