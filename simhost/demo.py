"""``make demo``: the main job on the embedded default.

Until the live mission is wired in, this prints the localization results (Tables 7 and 8, a worked
trilateration and identification).
"""

from __future__ import annotations

import sys


def main() -> int:
    from companion.localization.demo import main as localization_demo

    return int(localization_demo() or 0)


if __name__ == "__main__":
    sys.exit(main())
