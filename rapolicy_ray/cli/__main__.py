"""``python -m rapolicy_ray.cli``: the ``rapolicy`` command."""

import sys

from . import main

sys.exit(main())
