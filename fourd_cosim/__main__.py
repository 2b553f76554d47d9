"""``python -m fourd_cosim``: the fourd-cosim command."""

import sys

from .cli import main

sys.exit(main())
