"""pythonfmu entry module of the HalfBogieFrame FMU: suspension forces S[i] in; attachment motion za[i], vza[i] and contact kinematics x[i], v[i] out.

Equations: half_bogie.py; FMI plumbing: half_bogie_fmu.py (both vendored into the FMU as project files).
"""

import ctypes

# pythonfmu 0.7.0's fmi2Instantiate re-runs this source, then drops a reference to this namespace it never took: give one.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))

from half_bogie import FRAME  # noqa: E402
from half_bogie_fmu import HalfBogieSlave  # noqa: E402


class HalfBogieFrame(HalfBogieSlave):
    description = "Half-bogie frame (bounce, pitch) for a rail FMU that carries the wheels and the primary suspension"
    vehicle = FRAME
