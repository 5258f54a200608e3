"""Plants simulated outside the engine, driven by :class:`wmrtrack.runtime.Controller`:
MuJoCo (:mod:`wmrtrack.plants.mujoco`)."""
