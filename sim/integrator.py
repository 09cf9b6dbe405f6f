"""Fixed-step integration, kept apart from the dynamics so either can change alone."""

from __future__ import annotations

from collections.abc import Callable, Sequence


def rk4_step(
    f: Callable[..., list[float]], x: Sequence[float], dt: float, *inputs: object
) -> list[float]:
    """One classical Runge-Kutta step of ``dx/dt = f(x, *inputs)`` with the inputs held for ``dt`` s.

    Returns a new list; ``x`` is not modified.
    """
    k1 = f(x, *inputs)
    h = 0.5 * dt
    k2 = f([xi + h * ki for xi, ki in zip(x, k1)], *inputs)
    k3 = f([xi + h * ki for xi, ki in zip(x, k2)], *inputs)
    k4 = f([xi + dt * ki for xi, ki in zip(x, k3)], *inputs)
    s = dt / 6.0
    return [xi + s * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
