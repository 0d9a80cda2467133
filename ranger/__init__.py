"""RANGER navigation library."""
