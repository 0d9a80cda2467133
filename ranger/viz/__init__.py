"""Map images (PNG) for people and chat clients."""
