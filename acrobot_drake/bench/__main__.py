import sys

from acrobot_drake.bench.run import main

sys.exit(main())
