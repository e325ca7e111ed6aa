"""The paper's control law, pure math in the paper's z-up frame: no I/O, no clock, no globals."""

from vt_offboard.control.barrier import BarrierVTheta, LinearVTheta, VTheta
from vt_offboard.control.double_integrator import (
    AxisGains,
    DIJet,
    DoubleIntegratorLaw,
    SaturatedPD,
    SeparableJet,
    W_di,
    jacobians,
)
from vt_offboard.control.vector_thrust import (
    G_STANDARD,
    LawInput,
    LawOutput,
    LawOutputBatch,
    VectorThrustController,
    paper_controller,
)

__all__ = [
    "G_STANDARD",
    "AxisGains",
    "BarrierVTheta",
    "DIJet",
    "DoubleIntegratorLaw",
    "LawInput",
    "LawOutput",
    "LawOutputBatch",
    "LinearVTheta",
    "SaturatedPD",
    "SeparableJet",
    "VTheta",
    "VectorThrustController",
    "W_di",
    "jacobians",
    "paper_controller",
]
