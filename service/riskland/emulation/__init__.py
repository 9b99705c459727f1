"""Emulated flight: scenes, the synthetic generator, vehicle dynamics and the closed loop."""
