"""What every analysis script shares: taking a results folder from the command line."""

import sys
from collections.abc import Callable
from pathlib import Path

DEFAULT = Path("results/compare")


def run_on_folder(argv: list[str], *, needs: str, prog: str, report: Callable[[Path], str]) -> int:
    """Prints ``report(folder)`` for the folder named in argv (default results/compare).

    Returns 2, with one line on stderr, if the folder lacks the file ``needs``.
    """
    results = Path(argv[0]) if argv else DEFAULT
    if not (results / needs).is_file():
        print(f"{prog}: no {needs} in {str(results)!r}; run python -m acrobot_drake.compare first", file=sys.stderr)
        return 2
    print(report(results))
    return 0
