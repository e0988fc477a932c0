"""``python -m station.cli``: the ``pickstation`` command."""

import sys

from station.cli.main import main

sys.exit(main())
