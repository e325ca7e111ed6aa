"""Test helpers: numerical differentiation and random admissible states."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def central_diff(f: Callable[[float], Array], h: float = 1e-5) -> Array:
    """d/dh f(h) at 0 by the 4th-order central difference."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def central_diff2(f: Callable[[float], Array], h: float = 1e-4) -> Array:
    """d²/dh² f(h) at 0 by the 4th-order central difference."""
    return (-f(2 * h) + 16 * f(h) - 30 * f(0.0) + 16 * f(-h) - f(-2 * h)) / (12 * h * h)


def assert_close(actual: object, expected: object, rtol: float, atol: float, what: str) -> None:
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    np.testing.assert_allclose(a, e, rtol=rtol, atol=atol, err_msg=what)


def unit(x: Array) -> Array:
    return x / np.linalg.norm(x)


def random_unit_in_cone(rng: np.random.Generator, half_angle: float) -> Array:
    """A unit vector within ``half_angle`` (rad) of e3, uniform in angle."""
    th = rng.uniform(0, half_angle)
    az = rng.uniform(0, 2 * np.pi)
    return np.array([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), np.cos(th)])


def random_tangent(rng: np.random.Generator, n: Array, scale: float = 1.0) -> Array:
    """A random vector orthogonal to n (a valid paper ω)."""
    w = rng.normal(size=3) * scale
    return w - n * (n @ w)


def random_g_in_box(rng: np.random.Generator, g: float, r_xy: float, r_z: float) -> Array:
    """A gravity vector inside the box B(g e3, r) of assumption (2)."""
    return np.array(
        [rng.uniform(-r_xy, r_xy), rng.uniform(-r_xy, r_xy), g + rng.uniform(-r_z, r_z)]
    )
