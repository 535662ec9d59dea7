"""wmra for Python: write a planner for the wmra co-simulation in one function.

- :mod:`wmra.v1`: the messages (``wmra_pb2``, generated from ``proto/wmra/v1/wmra.proto`` by
  ``python/generate.py`` and checked in).
- :mod:`wmra.planner`: :func:`~wmra.planner.serve` runs ``plan(admission)`` as a planner on
  the bus and keeps the contract (headers, epochs, repeats, the history queryable, the
  liveliness token, clean shutdown).
- :mod:`wmra.trajectory`: segments from numpy coefficients (cubic Hermite pieces).
- :mod:`wmra.arm`: the arm's forward and closed-form inverse kinematics: the default model's
  constants and functions, and :class:`wmra.arm.Arm` for any model file (the track round the
  chair, the vertical rail: 4 or 5 DOF).
- :mod:`wmra.topics`: the key expressions.

The contract end to end is docs/planners.md.
"""

from wmra.planner import SCHEMA_VERSION, Admission, Reject, serve

__all__ = ["SCHEMA_VERSION", "Admission", "Reject", "serve"]
