"""Small 3-vector algebra shared by every term of the law.

A vector is a 3-tuple of components. A component is either a Python ``float`` (one state: plain
float arithmetic is several times faster than numpy on 3-element arrays) or a numpy array of shape
(N,) (N states at once). Every function here is written with ``+ - * / **`` only, so the same code
serves both; that is how the single and the vectorised evaluation give the same numbers.

``S(a) b = a × b`` (``cross``) and ``Π(x) b = b − x xᵀ b`` (``proj``), as in equations.md.
"""

from __future__ import annotations

from typing import Any, TypeAlias

#: One component: ``float`` or ``numpy.ndarray`` of shape (N,).
Scalar: TypeAlias = Any
#: A 3-vector as components (x, y, z).
Vec: TypeAlias = tuple[Scalar, Scalar, Scalar]


def add(a: Vec, b: Vec) -> Vec:
    """a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    """a − b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(k: Scalar, a: Vec) -> Vec:
    """k a."""
    return (k * a[0], k * a[1], k * a[2])


def axpy(k: Scalar, a: Vec, b: Vec) -> Vec:
    """k a + b."""
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2])


def dot(a: Vec, b: Vec) -> Scalar:
    """aᵀ b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    """S(a) b = a × b."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def proj(x: Vec, b: Vec) -> Vec:
    """Π(x) b = b − x (xᵀ b), for a unit vector x."""
    k = dot(x, b)
    return (b[0] - k * x[0], b[1] - k * x[1], b[2] - k * x[2])


def norm(a: Vec) -> Scalar:
    """‖a‖ (``** 0.5`` so floats and arrays both work)."""
    return (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) ** 0.5
