"""``artifacts/foxglove_layout.json``: a Foxglove layout plotting Delta f_i of the three designs, one Plot panel per area.

Channels and field paths come from :mod:`pipeline.simulation.archive` (one channel ``/<design>`` per
design, a message field ``area<i>`` per area with ``df`` in Hz inside, so the plotted path is
``/<design>.area<i>.df``), so the layout cannot drift from the archive. The file is
committed; ``python -m pipeline.simulation.foxglove`` rewrites it, and a test checks that
the committed file equals what this module writes.
"""
from __future__ import annotations

import json
from .archive import area_key, channel_topic
from ..infra.paths import REPO

DESIGNS = ("published", "integrated", "separated")
LABEL = {"published": "printed gains (simulated here)", "integrated": "our integrated design",
         "separated": "separated baseline"}
COLORS = {"published": "#404040", "integrated": "#1f77b4", "separated": "#d62728"}
LAYOUT_PATH = REPO / "artifacts" / "foxglove_layout.json"


def _plot(area: int, field: str = "df") -> dict:
    return {"title": f"Delta f_{area} (Hz), area {area}",
            "paths": [{"value": f"{channel_topic(d)}.{area_key(area - 1)}.{field}", "enabled": True, "timestampMethod": "receiveTime",
                       "label": LABEL[d], "color": COLORS[d]} for d in DESIGNS],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "top",
            "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def layout(n_areas: int = 3) -> dict:
    """Plot panels stacked in one column, equal heights (Foxglove's mosaic split tree)."""
    ids = [f"Plot!df_area{i}" for i in range(1, n_areas + 1)]

    def split(rest: list[str]):
        if len(rest) == 1:
            return rest[0]
        return {"first": rest[0], "second": split(rest[1:]), "direction": "column",
                "splitPercentage": round(100 / len(rest), 3)}
    return {"configById": {pid: _plot(i) for i, pid in enumerate(ids, start=1)}, "globalVariables": {},
            "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1, "messageOrder": "receiveTime"}, "layout": split(ids)}


def text(n_areas: int = 3) -> str:
    return json.dumps(layout(n_areas), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    from ..infra.artifacts import write_text
    print(write_text(LAYOUT_PATH, text()))
