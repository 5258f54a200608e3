"""The simulated robot's plant, importable from here: its home is
:mod:`wmrtrack.plants.model_stepper` (:class:`SimPlant`, the Eq 3 plant's
stepper) and :mod:`wmrtrack.plants.stepper` (:class:`PeriodRows`, the
stepper interface)."""

from wmrtrack.plants.model_stepper import SimPlant as SimPlant
from wmrtrack.plants.stepper import PeriodRows as PeriodRows
