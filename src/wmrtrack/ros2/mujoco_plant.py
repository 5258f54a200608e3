"""The simulated robot on MuJoCo, importable from here: its home is
:mod:`wmrtrack.plants.mujoco_stepper` (:class:`MujocoSimPlant`)."""

from wmrtrack.plants.mujoco_stepper import MujocoSimPlant as MujocoSimPlant
