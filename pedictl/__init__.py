"""pedictl package."""
