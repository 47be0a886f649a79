"""``python -m semgrasp_env`` runs the CLI."""

import sys

from semgrasp_env.cli import main

sys.exit(main())
