"""``python -m warpbiped.cli`` (what ``torchrun -m warpbiped.cli train ...`` runs): the ``warpbiped`` command."""

import sys

from warpbiped.cli import main

sys.exit(main())
