"""PD controllers, the descent law, the setpoint and the lander state machine. Pure: time is an
input, and nothing here does I/O. It may import the foundations and `risk/`, nothing else."""
