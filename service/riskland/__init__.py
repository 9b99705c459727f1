"""riskland: vision-based, risk-aware emergency landing for multirotors."""

__version__ = "0.1.0"
