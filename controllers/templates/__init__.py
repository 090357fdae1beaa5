"""controllers/templates package."""
