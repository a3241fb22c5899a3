"""Wheel: a rigid unsprung mass on the rail through a Hertz contact (the reference wheel)."""
