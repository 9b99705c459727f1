"""Errors that reach users. Each names the file, field or message at fault."""


class RisklandError(Exception):
    """Base of every error riskland raises on purpose."""


class ConfigError(RisklandError):
    """A configuration file or value is wrong; the message names the key."""


class InvalidInputError(RisklandError, ValueError):
    """An input to the pure core (pose, telemetry, risk image) is unusable."""
