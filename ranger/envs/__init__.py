"""Environments: where frames come from and where actions go."""
