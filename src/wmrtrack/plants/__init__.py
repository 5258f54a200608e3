"""Plants: how each ``[plant]`` type is simulated.

* :mod:`~wmrtrack.plants.registry`: the plant backends by ``[plant] type``
  (``model``, the Eq 3 plant the batch engine runs compiled; ``mujoco``),
  the one place a plant type is decided;
* :mod:`~wmrtrack.plants.stepper`: the stepper interface (a plant stepped one
  control period at a time, driven by a controller outside the engine) and
  :mod:`~wmrtrack.plants.model_stepper`, :mod:`~wmrtrack.plants.mujoco_stepper`,
  its two implementations; :mod:`~wmrtrack.plants.wheels`: the velocity mode's
  wheel loop;
* :mod:`~wmrtrack.plants.mujoco`: the MuJoCo loop driven by
  :class:`wmrtrack.runtime.Controller` (``simulate_mujoco``).
"""
