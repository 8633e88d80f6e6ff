"""The project's exceptions: one root, so a caller can catch everything payload-ctrl raises."""


class PayloadCtrlError(Exception):
    """Root of every error payload-ctrl raises on purpose."""


class InvalidInputError(PayloadCtrlError, ValueError):
    """A value given to payload-ctrl is unusable: NaN, infinite, out of range or of an unknown kind.

    Raised before anything changes, so the caller's state is as it was.
    """


class ConfigError(PayloadCtrlError, ValueError):
    """A configuration file or value is refused; the message names the key and the reason."""


class PortOpenError(ConfigError):
    """A link's port or socket did not open; ``__cause__`` is the error the open raised."""
