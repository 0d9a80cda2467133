"""Geometry: camera pose, keyframes and point maps from the camera stream."""
