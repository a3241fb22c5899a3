"""One package per model: its variables, its pythonfmu slave, its native sources, its reference CSVs."""
