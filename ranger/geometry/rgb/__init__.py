"""RGB-only geometry: planar keyframe SLAM from a monocular camera (tracking, keyframes,
plane-sweep depth, floor scale, retrieval, pose graph)."""
