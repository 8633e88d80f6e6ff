"""How the work region's boxes are drawn, in the workspace plot (matplotlib ``Rectangle``
keywords) and the replay's review (plotly shapes, their colours) alike."""

from __future__ import annotations

from typing import Any

ALLOWED_COLOR = "green"
KEEP_OUT_COLOR = "red"
ALLOWED_STYLE: dict[str, Any] = {"edgecolor": ALLOWED_COLOR, "linewidth": 2}
KEEP_OUT_STYLE: dict[str, Any] = {"edgecolor": KEEP_OUT_COLOR, "hatch": "//"}
