"""``python -m pedictl``."""

from pedictl.cli import main

main()
