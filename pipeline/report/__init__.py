"""The reviewer's report: the document (``document``), its HTML rendering (``html``) and the paper's
Figs. 3-8 redrawn (``figures``). Imports ``ledger`` and below."""
