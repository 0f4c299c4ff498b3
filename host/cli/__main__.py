"""``python -m impctl.host.cli``: the ``impctl`` command line."""

import sys

from . import main

sys.exit(main())
