"""The one door for every file ras-mav reads and every file it writes.

Reading: a regular file (FIFOs, devices, sockets and directories are refused by `stat`
before any `open`, and the open itself is non-blocking, so a FIFO swapped in between never
hangs), at most `limit_bytes(kind)` long (`--max-input-mb` raises it), read once. JSON and
TOML are parsed with a nesting limit and a digit limit on integers, and every failure of the
parser becomes the caller's one-line error.

Writing: a temporary file in the target's folder, renamed over the target only when the
target is missing or is a regular file; anything else (a device, a FIFO, a directory, a file
under /proc or /sys) is refused by `check_output` before any work starts. The new file's
mode follows the umask, as a plain open() would.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import tomllib
from collections.abc import Callable
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from ras_mav.errors import RasMavError, UsageError

MiB = 1 << 20
# Default size limits per kind of input, bytes (README: the memory each command takes).
LIMITS_BYTES: dict[str, int] = {
    "mission": 1 * MiB,
    "plan": 16 * MiB,  # a 100,000-step plan (the most a plan may hold) is about 12 MB
    "log": 96 * MiB,  # about 75 min of flight at PX4's link rates (75.6 MB per hour
    #                  measured); analyze holds about 27 MB per MB of log
    "attachment": 16 * MiB,
    "key": 4096,
}
MAX_DEPTH = 64  # nesting of JSON arrays/objects and TOML tables/arrays
MAX_INT_DIGITS = 20  # a JSON integer longer than this is refused (int64 has 19 digits)
_KERNEL_DIRS = ("/proc", "/sys")

_limit_override: ContextVar[int | None] = ContextVar("input_limit_bytes", default=None)

ErrorFactory = Callable[[str, str], RasMavError]  # (expected, found) -> the caller's error


def set_input_limit_mb(mb: float | None) -> None:
    """Raise (or lower) every input size limit for this context (the CLI's --max-input-mb)."""
    _limit_override.set(None if mb is None else int(mb * MiB))


def limit_bytes(kind: str) -> int:
    override = _limit_override.get()
    return override if override is not None else LIMITS_BYTES[kind]


def describe_mode(mode: int) -> str:
    """What a stat mode is, in words a user knows."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISREG, "a regular file")):
        if test(mode):
            return name
    return "a special file"


def read_bytes(path: str | Path, kind: str, error: ErrorFactory) -> bytes:
    """The whole of a regular file within its size limit, or the caller's one-line error."""
    path = Path(path)
    limit = limit_bytes(kind)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"an existing {kind} file", "no such file") from None
    except OSError as exc:
        raise error(f"a readable {kind} file", exc.strerror or str(exc)) from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"a regular {kind} file", describe_mode(st.st_mode))
    if st.st_size > limit:
        raise error(f"a {kind} file of at most {_size(limit)} (raise with --max-input-mb)",
                    f"{st.st_size:,} bytes")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"a readable {kind} file", exc.strerror or str(exc)) from None
    with os.fdopen(fd, "rb") as fh:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):  # swapped between stat and open
            raise error(f"a regular {kind} file", describe_mode(mode))
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise error(f"a readable {kind} file", exc.strerror or str(exc)) from None
    if len(data) > limit:
        raise error(f"a {kind} file of at most {_size(limit)} (raise with --max-input-mb)",
                    "a file that grew past the limit while read")
    return data


def read_text(path: str | Path, kind: str, error: ErrorFactory) -> str:
    data = read_bytes(path, kind, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error("UTF-8 text", f"an invalid byte at position {exc.start}") from None


def loads_json(text: str | bytes, error: Callable[[str, str, str], RasMavError]) -> Any:
    """JSON with integers of at most MAX_INT_DIGITS digits, no NaN/Infinity, nesting at most
    MAX_DEPTH. `error(where, expected, found)` builds the caller's error."""

    def parse_int(s: str) -> int:
        if len(s.lstrip("-")) > MAX_INT_DIGITS:
            raise _Refused(f"an integer of at most {MAX_INT_DIGITS} digits",
                           f"one of {len(s)} digits")
        return int(s)

    def parse_constant(s: str) -> float:
        raise _Refused("finite numbers", s)

    try:
        data = json.loads(text, parse_int=parse_int, parse_constant=parse_constant)
    except _Refused as exc:
        raise error("(content)", exc.expected, exc.found) from None
    except json.JSONDecodeError as exc:
        raise error(f"line {exc.lineno} column {exc.colno}", "valid JSON", exc.msg) from None
    except RecursionError:
        raise error("(content)", f"nesting at most {MAX_DEPTH} deep", "deeper nesting") from None
    except (ValueError, TypeError) as exc:
        raise error("(content)", "valid JSON", str(exc)) from None
    _check_depth(data, lambda: error("(content)", f"nesting at most {MAX_DEPTH} deep",
                                     "deeper nesting"))
    return data


def loads_toml(text: str, error: Callable[[str, str, str], RasMavError]) -> dict[str, Any]:
    """TOML with the same nesting and integer limits as loads_json."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error("(syntax)", "valid TOML", str(exc)) from None
    except RecursionError:
        raise error("(syntax)", f"nesting at most {MAX_DEPTH} deep", "deeper nesting") from None
    except (ValueError, TypeError) as exc:  # e.g. an integer past Python's digit limit
        raise error("(syntax)", "valid TOML numbers", str(exc)) from None
    _check_depth(data, lambda: error("(syntax)", f"nesting at most {MAX_DEPTH} deep",
                                     "deeper nesting"))
    big = _first_big_int(data)
    if big is not None:
        raise error("(content)", f"integers of at most {MAX_INT_DIGITS} digits",
                    f"one of {len(str(big))} digits")
    return data


class _Refused(ValueError):
    def __init__(self, expected: str, found: str) -> None:
        super().__init__(expected)
        self.expected, self.found = expected, found


def _check_depth(data: Any, error: Callable[[], RasMavError]) -> None:
    todo: list[tuple[Any, int]] = [(data, 1)]
    while todo:
        value, depth = todo.pop()
        if isinstance(value, dict):
            items = list(value.values())
        elif isinstance(value, list):
            items = value
        else:
            continue
        if depth > MAX_DEPTH:
            raise error()
        todo.extend((v, depth + 1) for v in items if isinstance(v, dict | list))


def _first_big_int(data: Any) -> int | None:
    todo = [data]
    limit = 10 ** MAX_INT_DIGITS
    while todo:
        value = todo.pop()
        if isinstance(value, dict):
            todo.extend(value.values())
        elif isinstance(value, list):
            todo.extend(value)
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) >= limit:
            return value
    return None


def _size(n: int) -> str:
    return f"{n / MiB:g} MiB ({n:,} bytes)" if n >= MiB else f"{n:,} bytes"


# --- writing ---------------------------------------------------------------------------

def check_output(path: str | Path, option: str) -> Path:
    """Refuse, before any work, an output path that is not missing or a regular file."""
    path = Path(path)
    _refuse_kernel(path, option)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise UsageError(option, "a writable file name", f"{path}: {exc.strerror}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise UsageError(option, "a regular file or a new file name",
                         f"{path}: {describe_mode(st.st_mode)}")
    parent = _existing_ancestor(path.parent)
    if not parent.is_dir():
        raise UsageError(option, "a file name in a folder",
                         f"{path}: {parent} is {describe_mode(parent.stat().st_mode)}")
    return path


def check_output_dir(path: str | Path, option: str) -> Path:
    """Refuse, before any work, an output folder that exists and is not a folder."""
    path = Path(path)
    _refuse_kernel(path, option)
    ancestor = _existing_ancestor(path)
    if not ancestor.is_dir():
        raise UsageError(option, "a folder or a new folder name",
                         f"{ancestor}: {describe_mode(ancestor.stat().st_mode)}")
    return path


def write_atomic(path: str | Path, data: bytes | str, option: str = "output") -> Path:
    """Write `data` beside `path` and rename it into place (never half-written)."""
    path = check_output(path, option)
    tmp = new_temp(path, option)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        promote(tmp, path, option)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: Any, option: str = "output") -> Path:
    return write_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n", option)


def new_temp(path: Path, option: str = "output", tag: str = "") -> Path:
    """An empty temporary file `.NAME.TAGxxxxxxxx.part` in `path`'s folder (created), with
    the umask's mode."""
    check_output(path, option)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.{tag}", suffix=".part", dir=path.parent)
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(name, 0o666 & ~mask)
    return Path(name)


def promote(tmp: Path, path: Path, option: str = "output") -> None:
    """Rename `tmp` over `path`, checking again that `path` is missing or regular."""
    check_output(path, option)
    os.replace(tmp, path)


def _refuse_kernel(path: Path, option: str) -> None:
    resolved = str(path.resolve())
    for root in _KERNEL_DIRS:
        if resolved == root or resolved.startswith(root + "/"):
            raise UsageError(option, "a file outside /proc and /sys", str(path))


def _existing_ancestor(path: Path) -> Path:
    path = path if str(path) else Path(".")
    while not path.exists() and path != path.parent:
        path = path.parent
    return path
