"""Emulated flight: scenes and their labels, the scene camera and the ground's fine grain, the
synthetic generator, agents, vehicle dynamics, the closed loop, the uncontrolled baseline, the
MAVLink test vehicle, and the segmenter choice (the network, or the oracle that reads a scene's
labels). It may import the foundations, the core (risk, perception, control) and `vehicle/` for
the dialects the test vehicle speaks; never the daemon, records, training or evaluation."""
