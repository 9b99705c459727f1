"""riskland: vision-based, risk-aware emergency landing for multirotors.

The package root holds only the foundations that every part shares: the configuration, the
errors, the camera geometry, and the records the core reads (telemetry, camera views). Each
folder below names its role and what it may import; docs/architecture.md draws the whole map."""

__version__ = "0.1.0"
