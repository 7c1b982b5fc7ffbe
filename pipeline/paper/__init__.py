"""The paper as data: case files (``cases``: Table 1, the theorems' parameters, published gains) and the
compiled numbers of its equations and figures (``numbering``). Imports only ``infra``."""
