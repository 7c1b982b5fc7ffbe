"""The N-area LFC plant and the unknown-input observer algebra (Sections 2 and 3.1).

``plant``: Eqs. (1)-(2); ``network``: the tie-line interconnection; ``observer``: the observer
matrices of Eqs. (5)-(10); ``design``: designs as gains; ``closedloop``: the implemented
closed loop (the composite system is Eq. (14)); ``outputs``: the controlled outputs C_x, C_e;
``obstruction``: the conserved tie-line mode. Imports only ``paper`` and ``infra``."""
