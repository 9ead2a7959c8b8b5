"""``python -m impactctl`` runs the CLI."""

import sys

from impactctl.cli.app import main

sys.exit(main())
