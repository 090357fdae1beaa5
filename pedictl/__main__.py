"""``python -m pedictl``."""

from pedictl.cli.main import main

main()
