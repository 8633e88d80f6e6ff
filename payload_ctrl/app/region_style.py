"""How the work region's boxes are drawn, in the workspace plot and the replay's review alike
(matplotlib ``Rectangle`` keywords)."""

from __future__ import annotations

from typing import Any

ALLOWED_STYLE: dict[str, Any] = {"edgecolor": "green", "linewidth": 2}
KEEP_OUT_STYLE: dict[str, Any] = {"edgecolor": "red", "hatch": "//"}
