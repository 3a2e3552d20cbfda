"""``python -m lerobot_rowturn.cli``: the ``rowturn`` console script."""

import sys

from lerobot_rowturn.cli import main

sys.exit(main())
