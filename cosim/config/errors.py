"""The errors of a user's file: each message names the file, the section and the key."""

__all__ = ["ConfigError", "CaseError", "ScenarioError", "SweepError"]


class ConfigError(ValueError):
    """A case, scenario or sweep file is malformed or does not fit its FMUs (command-line exit 2)."""


class CaseError(ConfigError):
    """A case file is malformed or does not fit its FMUs."""


class ScenarioError(ConfigError):
    """A scenario file is malformed or does not fit the system it is run with."""


class SweepError(ConfigError):
    """A sweep spec is malformed."""
