"""`riskland bench`: the core's per-frame stage timings and whole emulated landings (core.py),
and the daemon against the MAVLink test vehicle (e2e.py). It sits above the daemon and may
import it, the emulator, the vehicle side, the core and the foundations; only the command line
imports it."""
