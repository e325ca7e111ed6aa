"""The law (13)–(32) at one state, compiled: the kernel of the compiled paths.

The arithmetic is :mod:`vt_offboard.control.law_core`'s (written once, plain Python): this
module only compiles it. :func:`law_scalar` is
:func:`vt_offboard.control.law_core.law_scalar` through :func:`vt_offboard._jit.jit_inline`
(numba when it imports and ``VT_PURE`` is not 1, else the plain function; ``.py_func`` is
the plain one), and its callees, the one formula of each term
(:func:`~vt_offboard.control.double_integrator.axis_jet` (8)–(11), :func:`~vt_offboard.
control.double_integrator.w_di` (12),
:func:`~vt_offboard.control.barrier.barrier_terms` and :func:`~vt_offboard.control.barrier.
linear_terms` (21), :func:`~vt_offboard.control.law_core.outside` (22), the law's three
stages :func:`~vt_offboard.control.law_core.thrust_terms`, :func:`~vt_offboard.control.
law_core.flow_terms`, :func:`~vt_offboard.control.law_core.omega_tau_terms`, and
:func:`~vt_offboard.control.law_core.law_terms` that feeds them), are registered to be inlined
into compiled code. Called from a compiled caller (a compiled ``evaluate_batch`` is a loop
over it, :mod:`vt_offboard.control.batch_compiled`; the campaign's closed loop,
:mod:`vt_offboard.campaign.loop`) it is inlined too.

Importing this module imports numba when it is installed: the bridge's law, which runs the
same plain function in CPython, does not import it.
"""

from __future__ import annotations

from vt_offboard._jit import jit_inline, jitable, jitable_as
from vt_offboard.control import law_core
from vt_offboard.control.barrier import barrier_terms, linear_terms
from vt_offboard.control.double_integrator import axis_jet, w_di
from vt_offboard.control.law_core import LawParams, ScalarLawOutput, law_params


def _outside_compiled(xi: float, eps: float) -> bool:
    """:func:`~vt_offboard.control.law_core.outside` in compiled code (floats only)."""
    return not xi < eps


jitable(axis_jet)
jitable(w_di)
jitable(barrier_terms)
jitable(linear_terms)
jitable(law_core.thrust_terms)
jitable(law_core.flow_terms)
jitable(law_core.omega_tau_terms)
jitable(law_core.law_terms)
jitable_as(law_core.outside, _outside_compiled)
#: The law at one state, compiled (the plain function as ``.py_func``).
law_scalar = jit_inline(law_core.law_scalar)

__all__ = ["LawParams", "ScalarLawOutput", "axis_jet", "law_params", "law_scalar"]
