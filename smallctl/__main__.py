"""``python -m smallctl`` runs the CLI."""

import sys

from smallctl.app.cli import main

sys.exit(main())
