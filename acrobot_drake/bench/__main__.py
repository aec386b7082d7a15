import sys

from acrobot_drake.bench.run import main
from acrobot_drake.cli import run_tool

sys.exit(run_tool(main, prog="python -m acrobot_drake.bench"))
