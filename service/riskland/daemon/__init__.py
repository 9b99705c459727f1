"""`riskland serve`, the companion service, in parts: the link and its setup, trigger handling in
STANDBY, the control task, the perception worker with its warm memory, the flight recorder and
the hand-back, which `service.Daemon` wires together; beside them the emergency's episode, the
control watchdog, systemd's notify protocol, `riskland install-service` and the deploy files.
It is the shell around the pure core: it may import the foundations, the core (risk,
perception, control), vehicle/, camera/, records/ and the emulator's scene source and
segmenters, never training/, evaluation/ or bench/."""
