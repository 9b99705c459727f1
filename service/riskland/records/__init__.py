"""What a landing leaves behind and how people look at it: the decision log and the flight logs
(JSON lines), their replay, the Fig. 6 overlay of a decision, annotated H.264 videos and the
trajectory plot. It may import the foundations, the core, camera/ and emulation/ (a replay
renders the scene again); the daemon, the demo and the trials build on it."""
