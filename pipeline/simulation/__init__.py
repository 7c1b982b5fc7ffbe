"""Exact disturbance simulations of plant + observers + controllers (``simulate``), their MCAP archive
(``archive``, ``foxglove``) and the time-response metrics read back from it (``metrics``). Imports only
``model`` and below."""
