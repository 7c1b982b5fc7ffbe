"""The reviewer's report: the document (``document``: its assembly and the stage, from ``summary``,
``ledger_view``, ``sections``, ``captions``, ``appendix``, ``tables`` and ``markdown``), its HTML
rendering (``html``) and the paper's Figs. 3-8 redrawn (``figures``). Imports ``ledger`` and below."""
