"""pythonfmu entry module of the SprungHalfBogie FMU: wheel motion z[i], vz[i] in; suspension forces S[i], contact kinematics x[i], v[i] and za[i] out.

Equations: half_bogie.py; FMI plumbing: half_bogie_fmu.py (both vendored into the FMU as project files).
"""

import ctypes

# pythonfmu 0.7.0's fmi2Instantiate re-runs this source, then drops a reference to this namespace it never took: give one.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))

from half_bogie import SPRUNG  # noqa: E402
from half_bogie_fmu import HalfBogieSlave  # noqa: E402


class SprungHalfBogie(HalfBogieSlave):
    description = "Half-bogie frame on its primary suspension for a rail FMU that carries the wheels"
    vehicle = SPRUNG
