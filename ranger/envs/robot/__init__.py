"""Real robots behind the Environment protocol: the HTTP robot bridge (protocol.py,
http_env.py, a reference bridge over the simulator in sim_bridge.py), discrete actions as
timed velocity commands (motion.py) and the safety bounds (safety.py)."""
