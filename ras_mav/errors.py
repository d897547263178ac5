"""One root error; each subclass writes its own one-line message (what, where, expected, found)."""

from __future__ import annotations


class RasMavError(Exception):
    """Root of every error ras-mav reports to a user (exit status 2 unless said otherwise)."""

    exit_status = 2


class MissionError(RasMavError):
    """A mission file is unreadable or a key in it is wrong."""

    def __init__(self, file: str, key_path: str, expected: str, found: object) -> None:
        self.file, self.key_path, self.expected, self.found = file, key_path, expected, found
        super().__init__(f"{file}: {key_path}: expected {expected}, found {_show(found)}")


class PlanFormatError(RasMavError):
    """A plan file is unreadable, of another format, or inconsistent."""

    def __init__(self, file: str, key_path: str, expected: str, found: object) -> None:
        self.file, self.key_path, self.expected, self.found = file, key_path, expected, found
        super().__init__(f"{file}: {key_path}: expected {expected}, found {_show(found)}")


class UsageError(RasMavError):
    """A command-line argument is wrong."""

    def __init__(self, option: str, expected: str, found: object) -> None:
        super().__init__(f"{option}: expected {expected}, found {_show(found)}")


class LinkError(RasMavError):
    """The MAVLink endpoint is unreachable, silent, or refused a request."""


class NoVehicleError(LinkError):
    """No vehicle answered (no heartbeat in time): the input was fine, the flight failed."""

    exit_status = 1


class LogFormatError(RasMavError):
    """A flight log is not a usable MCAP file."""


class TimeLimitError(RasMavError):
    """A bounded piece of work (verifying a plan) ran past its time limit: not checked."""

    exit_status = 1


def _plain(value: object) -> object:
    """numpy scalars and arrays as the Python numbers and lists they hold (no np.float64)."""
    if hasattr(value, "dtype") and hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _show(value: object) -> str:
    text = repr(_plain(value))
    return text if len(text) <= 240 else text[:237] + "..."
