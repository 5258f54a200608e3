"""A saved run read back as its plant backend's kind of result."""

from __future__ import annotations

from os import PathLike
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from wmrtrack.report.result import Result

__all__ = ["load_result"]


def load_result(folder: str | PathLike[str]) -> Result:
    """The :class:`~wmrtrack.report.result.Result` saved in ``folder`` (by
    :meth:`Result.save <wmrtrack.report.result.Result.save>`, ``wmrtrack run
    --out``), equal (``==``, every channel bit for bit) to the one that was
    saved, as its plant backend's kind of result
    (:meth:`wmrtrack.plants.registry.PlantBackend.result_kind`: on the MuJoCo
    plant a :class:`~wmrtrack.plants.mujoco.MujocoResult`).  Raises
    :class:`~wmrtrack.errors.ScenarioError` (one line) for a folder that is
    not a run's (:func:`wmrtrack.report.saved.read_result`).
    """
    from wmrtrack.plants.registry import backend_of
    from wmrtrack.report.saved import read_result

    return read_result(folder, lambda scenario: backend_of(scenario).result_kind())
