"""Perception: open-vocabulary detection, masks and embeddings behind protocols."""
