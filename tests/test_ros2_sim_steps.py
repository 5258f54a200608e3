"""The real-time sim's runs of steps: a message that arrived at ``at`` takes effect
at the first dt step whose time is at or after it, as the step-by-step loop
it replaced applied it (no rclpy needed)."""

from __future__ import annotations

import random

from wmrtrack.ros2.sim_node import _first_step


def _step_by_step(at, start, dt, k, k_end):
    for j in range(k + 1, k_end + 1):
        if start + j * dt >= at:
            return j
    return k_end


def test_a_message_takes_effect_where_the_step_by_step_loop_applied_it():
    rng = random.Random(7)
    for _ in range(20000):
        dt = rng.choice([1e-3, 2e-3, 1e-4, 0.01, 1 / 3 * 1e-3])
        start = rng.uniform(0.0, 1e5)
        k = rng.randrange(0, 10**6)
        k_end = k + rng.randrange(1, 12)
        j = rng.randrange(k, k_end + 3)
        at = start + j * dt + rng.choice([0.0, -1e-12, 1e-12, rng.uniform(-dt, dt)])
        assert _first_step(at, start, dt, k, k_end) == _step_by_step(at, start, dt, k, k_end)
