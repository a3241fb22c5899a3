"""railgreen: Green's functions of a discretely supported Timoshenko rail (physics core, no FMI)."""

from .track import FIELDS, TrackParameterError, TrackParameters, default_track_path, paper_track

__version__ = "0.1.0"

__all__ = ["FIELDS", "TrackParameterError", "TrackParameters", "default_track_path", "paper_track", "__version__"]
