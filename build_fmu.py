"""Build the RailTrack FMU from a track file (the FMU itself arrives with the kernel/FMU issue).

    python build_fmu.py [--track FILE.toml]

For now it validates the track and reports what a kernel would be built from; it exits with
status 2 and says so, rather than pretending to build an FMU.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from railgreen import FIELDS, TrackParameters, default_track_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", type=Path, default=default_track_path(), help="track TOML (default: the paper's)")
    args = parser.parse_args(argv)
    track = TrackParameters.from_toml(args.track)
    print(f"track {args.track}: hash {track.content_hash()[:12]}")
    for f in FIELDS:
        print(f"  {f.section}.{f.key:<28} {getattr(track, f.attribute):<12.6g} {f.unit}")
    print("FMU building is not implemented yet (see the kernel/FMU issue).", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
