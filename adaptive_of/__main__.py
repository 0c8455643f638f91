"""Run the command-line interface as ``python -m adaptive_of``."""

from .cli import main

raise SystemExit(main())
