"""``python -m hcvstr``: the same as the ``hcvstr`` command."""

import sys

from .cli import main

sys.exit(main())
