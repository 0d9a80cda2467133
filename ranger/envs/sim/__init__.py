"""The built-in indoor simulator: procedural apartments, CPU ray-cast rendering, agent."""
