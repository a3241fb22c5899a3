"""RailTrack: rail displacement at N moving contacts from their forces (Green's-function kernel)."""
