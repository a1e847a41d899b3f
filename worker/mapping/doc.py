"""The placement document written by `egocart map` (JSON), read by accept, the API and the page."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from backend.domain.placement import piece_from_doc, placement_json, set_points

# The piece/placement JSON and the admin's fit live in backend.domain.placement (the API applies
# an admin's points too); this module reads and checks the file.


def load_doc(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(Path(path).read_text())
    if doc.get("version") != 1 or "pieces" not in doc:
        raise ValueError(f"{path} is not a placement file written by `egocart map`")
    return doc


__all__ = ["load_doc", "piece_from_doc", "placement_json", "set_points"]
