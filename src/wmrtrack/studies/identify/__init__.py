"""The plant of Eq 3 identified from a recorded run: ``wmrtrack identify``.

M and I, and on request the constant, Coulomb and viscous friction terms, are
fitted by least squares on the integral form of Eq 3 over non-overlapping
windows (``fit``), with intervals, an excitation check, a held-out
prediction, the Eq 21-22 gains from the identified bounds and a scenario
(``result``).

Modules: ``spec`` (the ``[identify]`` table), ``log`` (the log and its
checks), ``bag`` (rosbag2 input), ``smoothing`` (velocities from poses),
``integrals``, ``fit``, ``result`` (:class:`Identification`), ``run``
(:func:`identify`), ``design`` (the excitation scenario), ``outputs`` (the
files), ``command`` (the CLI command).
"""

from wmrtrack.studies.identify.log import Log
from wmrtrack.studies.identify.result import Identification
from wmrtrack.studies.identify.run import identify
from wmrtrack.studies.identify.spec import IdentifySpec

__all__ = ["Identification", "IdentifySpec", "Log", "identify"]
