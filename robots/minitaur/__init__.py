"""robots/minitaur package."""
