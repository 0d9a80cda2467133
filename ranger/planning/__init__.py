"""Planning: high-level waypoint selection with a blacklist, Fast Marching local planner."""
