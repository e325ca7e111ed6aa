"""The project's exception hierarchy: one base, each error also a builtin."""


class VtOffboardError(Exception):
    """Base of every error raised on purpose by vt_offboard."""


class ConfigError(VtOffboardError, ValueError):
    """A gain, bound or option violates an assumption of the paper or is out of range."""


class InvalidStateError(VtOffboardError, ValueError):
    """A state or reference handed to the law is not admissible (non-finite, |n| != 1, ξ ≥ ε)."""
