"""Sensors: what the controller measures of the true state."""

from wmrtrack.jit import njit
from wmrtrack.model.layout import layout
from wmrtrack.model.random import gauss, sample_index

SENSOR_FIELDS = (
    "noise_position",
    "noise_heading",
    "noise_velocity",
    "noise_omega",
    "period",
    "seed",
    "stream",
)
SENSOR = layout("SensorParams", SENSOR_FIELDS)
"""Columns of :func:`noisy_sensor`'s table."""


@njit(cache=True, inline="always")
def exact_sensor(t, x, y, th, v, w, NP, i):
    """Perfect measurement: the controller sees the true state."""
    return x, y, th, v, w


@njit(cache=True, inline="always")
def noisy_sensor(t, x, y, th, v, w, NP, i):
    """x, y + N(0, s_p^2), theta + N(0, s_h^2), v + N(0, s_v^2), omega + N(0, s_w^2)
    (``NP`` in :data:`SENSOR_FIELDS`), the draws of sample floor(t / period),
    held constant in between."""
    n = sample_index(t, NP[i, SENSOR.period])
    seed = NP[i, SENSOR.seed]
    stream = NP[i, SENSOR.stream]
    return (
        x + NP[i, SENSOR.noise_position] * gauss(seed, stream, n, 0),
        y + NP[i, SENSOR.noise_position] * gauss(seed, stream, n, 1),
        th + NP[i, SENSOR.noise_heading] * gauss(seed, stream, n, 2),
        v + NP[i, SENSOR.noise_velocity] * gauss(seed, stream, n, 3),
        w + NP[i, SENSOR.noise_omega] * gauss(seed, stream, n, 4),
    )
