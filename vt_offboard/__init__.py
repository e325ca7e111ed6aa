"""vt-offboard: the vector-thrust position controller of the paper, flown over MAVLink offboard.

Layout (see README): ``control/`` is the pure law in the paper's z-up frame; ``trajectory`` gives
references with analytic derivatives to the 4th; ``simulate`` closes the loop of system (1)
in-process; ``cli`` is the thin command-line layer.
"""

__version__ = "0.1.0"
