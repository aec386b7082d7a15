"""``python -m acrobot_drake.paper_weights``: the paper MPC's weight W (see :mod:`acrobot_drake.paper.weights`)."""

import sys

from acrobot_drake.cli import run_tool
from acrobot_drake.paper.weights import main

if __name__ == "__main__":
    sys.exit(run_tool(main, prog="python -m acrobot_drake.paper_weights"))
