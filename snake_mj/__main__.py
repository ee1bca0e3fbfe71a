"""``python -m snake_mj COMMAND ...``: the ``snake-mj`` console script (``snake_mj.cli``)."""

import sys

from snake_mj.cli import main

sys.exit(main())
