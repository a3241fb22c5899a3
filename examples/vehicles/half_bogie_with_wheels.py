"""pythonfmu entry module of the HalfBogieWithWheels FMU: contact forces F[i] in; wheel motion z[i], vz[i], contact kinematics x[i], v[i] and S[i] out.

Equations: half_bogie.py; FMI plumbing: half_bogie_fmu.py (both vendored into the FMU as project files).
"""

import ctypes

# pythonfmu 0.7.0's fmi2Instantiate re-runs this source, then drops a reference to this namespace it never took: give one.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))

from half_bogie import WITH_WHEELS  # noqa: E402
from half_bogie_fmu import HalfBogieSlave  # noqa: E402


class HalfBogieWithWheels(HalfBogieSlave):
    description = "Half-bogie frame, primary suspension and wheels for a rail FMU that is only a contact force element"
    vehicle = WITH_WHEELS
