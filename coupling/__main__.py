"""``python -m coupling``: the ``grainbridge`` command."""
import sys

from .cli import main

sys.exit(main())
