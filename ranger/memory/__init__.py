"""Keyframe memory bank."""
