"""``python -m sb3_uam.explain MODEL --out DIR``: see :mod:`sb3_uam.explain.cli`."""

import sys

from sb3_uam.explain.cli import main

sys.exit(main())
