"""Helpers every layer may import (controllers/, robots/, objects/, pedictl/); imports none of them."""
