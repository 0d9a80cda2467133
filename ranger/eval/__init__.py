"""Evaluation: episodes, metrics, benchmark runner."""
