"""PD controllers, the descent law and the lander state machine. Pure: time is an input."""
