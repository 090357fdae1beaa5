"""``python -m pedictl``: the console entry point (signal handlers first, then the CLI)."""

from pedictl.cli.entry import main

main()
