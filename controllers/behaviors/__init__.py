"""controllers/behaviors package."""
