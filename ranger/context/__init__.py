"""Contextual video: reading it, indexing its keyframes for relocalisation, the prior map it gives."""
