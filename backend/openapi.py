"""Write the API's OpenAPI schema to a file (the frontend generates its TypeScript client from it).

python -m backend.openapi frontend/openapi.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from backend.api.main import create_app


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path("frontend/openapi.json")
    schema = create_app().openapi()
    out.write_text(json.dumps(schema, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out} ({len(schema.get('paths', {}))} paths)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
