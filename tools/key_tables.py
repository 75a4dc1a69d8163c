"""Regenerate the key tables of docs/configuration.md from the configuration schema.

    python tools/key_tables.py          # rewrite the page
    python tools/key_tables.py --check  # exit 1 if the page is out of date

tests/test_docs.py runs the check.
"""

from __future__ import annotations

import sys
from pathlib import Path

from stsmc_pin.config.schema import fill_key_tables

PAGE = Path(__file__).resolve().parent.parent / "docs" / "configuration.md"


def main(argv: list[str]) -> int:
    text = PAGE.read_text(encoding="utf-8")
    filled = fill_key_tables(text)
    if "--check" in argv:
        return 0 if filled == text else 1
    PAGE.write_text(filled, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
