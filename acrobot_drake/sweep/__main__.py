"""``python -m acrobot_drake.sweep``: see :mod:`acrobot_drake.sweep.cli`."""

import sys

from acrobot_drake.sweep.cli import main

if __name__ == "__main__":
    sys.exit(main())
