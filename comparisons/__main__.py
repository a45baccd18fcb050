"""Command line: ``python -m comparisons paper|run|check`` (see :mod:`comparisons.cli`)."""
import sys

from .cli import main

sys.exit(main())
