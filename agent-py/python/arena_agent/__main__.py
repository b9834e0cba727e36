"""``python -m arena_agent``: see :mod:`arena_agent.cli`."""

import sys

from arena_agent.cli import main

sys.exit(main())
