"""``python -m smallctl`` runs the CLI."""

import sys

from smallctl.cli import main

sys.exit(main())
