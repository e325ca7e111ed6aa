"""The 3-vector types shared by every term of the law.

A vector is a 3-tuple of components. A component is either a Python ``float`` (one state: plain
float arithmetic is several times faster than numpy on 3-element arrays) or a numpy array of shape
(N,) (N states at once). The law's arithmetic is written with ``+ - * / **`` only, so the same
code serves both; that is how the single and the vectorised evaluation give the same numbers.
"""

from __future__ import annotations

from typing import Any, TypeAlias

#: One component: ``float`` or ``numpy.ndarray`` of shape (N,).
Scalar: TypeAlias = Any
#: A 3-vector as components (x, y, z).
Vec: TypeAlias = tuple[Scalar, Scalar, Scalar]
