"""Load controller scripts: a Python file, its module namespace with the API globals, one class.

A script file is executed in a fresh namespace (one per controller instance) that already holds the
API globals of :func:`gambol.scripting.api.build_namespace`, so the paper's script runs unmodified:
`skeleton`, `getPosition`, `isColliding` are simply there. Errors name the file and line.
"""

from __future__ import annotations

import builtins
import inspect
import signal
import threading
import traceback
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from gambol.debug import debugging


class ScriptError(Exception):
    """A controller script failed to load or raised; `where` is "file:line"."""

    def __init__(self, message: str, where: str = "", tb: str = "", phase: str = "load"):
        self.message, self.where, self.tb, self.phase = message, where, tb, phase
        super().__init__(f"{where}: {message}" if where else message)


@dataclass
class LoadedScript:
    path: Path
    mtime_ns: int
    namespace: dict[str, Any]
    cls: type
    class_name: str


def script_location(tb: TracebackType | None, path: Path) -> str:
    """The innermost traceback frame inside the script file as "file:line" (else the innermost frame)."""
    frames = traceback.extract_tb(tb)
    target = str(path)
    for fr in reversed(frames):
        if fr.filename == target:
            return f"{fr.filename}:{fr.lineno}"
    if frames:
        return f"{frames[-1].filename}:{frames[-1].lineno}"
    return target


def script_fault(exc: BaseException, worker: bool = False) -> bool:
    """Whether an exception that came out of script code is the script's to answer for (reported with file:line,
    the script stopped, the host going on) rather than the process's. Every Exception; SystemExit (sys.exit() in
    a script ends that script, not the host); KeyboardInterrupt raised by the script itself: always in a worker
    thread (signals reach only the main thread), and in the main thread when SIGINT does not raise it (the
    nodes handle SIGINT themselves), so a real Ctrl-C still stops an in-process host."""
    if isinstance(exc, (Exception, SystemExit)):
        return True
    if isinstance(exc, KeyboardInterrupt):
        if worker or threading.current_thread() is not threading.main_thread():
            return True
        return signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    return False


def script_traceback(exc: BaseException, path: Path) -> str:
    """The traceback of an exception out of a script: only the script file's own frames (the host's and the
    API's are the toolkit's business, not the script's author's); all of them with --debug / GAMBOL_DEBUG=1."""
    if debugging():
        return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    frames = [fr for fr in traceback.extract_tb(exc.__traceback__) if fr.filename == str(path)]
    head = "Traceback (most recent call last; the script's frames, all with --debug):\n"
    return head + "".join(traceback.format_list(frames)) + "".join(traceback.format_exception_only(type(exc), exc))


def describe_exception(exc: BaseException, path: Path, phase: str) -> ScriptError:
    if isinstance(exc, SyntaxError) and exc.filename == str(path):
        where = f"{exc.filename}:{exc.lineno}"
        text = (exc.text or "").strip()
        msg = f"SyntaxError: {exc.msg}" + (f" ({text})" if text else "")
        return ScriptError(msg, where, "".join(traceback.format_exception_only(type(exc), exc)), phase)
    message = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, SystemExit):
        message += " (sys.exit() in a script stops that script only)"
    return ScriptError(message, script_location(exc.__traceback__, path), script_traceback(exc, path), phase)


def controller_classes(namespace: dict[str, Any], module_name: str) -> list[type]:
    """Classes defined in the script itself that have a step() method (imports are left out)."""
    out = []
    for value in namespace.values():
        if inspect.isclass(value) and getattr(value, "__module__", None) == module_name \
                and callable(getattr(value, "step", None)):
            out.append(value)
    return out


def load_script(path: Path, class_name: str | None, api_globals: dict[str, Any]) -> LoadedScript:
    """Execute the file in a new namespace with the API globals and return its controller class.
    Raises ScriptError (file:line) for a missing file, a syntax error, an exception at import time,
    or a missing/ambiguous class."""
    path = Path(path).resolve()
    source, mtime = read_script(path)
    module_name = f"gambol_script.{path.stem}"
    try:
        code = compile(source, str(path), "exec")
    except SyntaxError as exc:
        if exc.filename != str(path):    # (null bytes: a SyntaxError of no file)
            raise ScriptError(f"SyntaxError: {exc.msg}", f"{path}:{exc.lineno or 1}") from None
        raise describe_exception(exc, path, "load") from None
    except (ValueError, RecursionError, MemoryError) as exc:   # null bytes; nesting too deep to compile
        raise ScriptError(f"cannot compile controller script: {type(exc).__name__}: {exc}", str(path)) from None
    ns: dict[str, Any] = {"__name__": module_name, "__file__": str(path), "__builtins__": builtins}
    ns.update(api_globals)
    try:
        exec(code, ns)  # noqa: S102 - running the user's controller script is the point
    except BaseException as exc:  # sys.exit() at import is the script's fault too (script_fault)
        if not script_fault(exc):
            raise
        raise describe_exception(exc, path, "load") from None
    classes = controller_classes(ns, module_name)
    if class_name:
        cls = ns.get(class_name)
        if not inspect.isclass(cls):
            found = ", ".join(c.__name__ for c in classes) or "none"
            raise ScriptError(f"no class {class_name!r} in the script (controller classes: {found})", f"{path}:1")
        if not callable(getattr(cls, "step", None)):
            raise ScriptError(f"class {class_name!r} has no step() method", _class_where(cls, path))
    else:
        if len(classes) != 1:
            found = ", ".join(c.__name__ for c in classes) or "none"
            others = [v.__name__ for v in ns.values() if inspect.isclass(v) and v.__module__ == module_name
                      and v not in classes]
            if not classes:
                raise ScriptError("no controller class in the script (a class with a step() method)"
                                  + (f"; classes without step(): {', '.join(others)}" if others else ""),
                                  f"{path}:1")
            raise ScriptError(f"say which class to run: the script defines {len(classes)} controller classes "
                              f"({found})", f"{path}:1")
        cls = classes[0]
    check_controller_class(cls, path)
    return LoadedScript(path, mtime, ns, cls, cls.__name__)


# a controller script bigger than this is a mistake (a log, a data dump): refused before it is read
MAX_SCRIPT_BYTES = 4 * 1024 * 1024


def read_script(path: Path) -> tuple[str, int]:
    """(text, mtime_ns) of a script: a regular UTF-8 text file of at most MAX_SCRIPT_BYTES. A folder, a FIFO, a
    binary file or a 50 MB one is a ScriptError before it is read or compiled (compiling 50 MB takes a minute)."""
    import stat

    try:
        st = path.stat()
        if stat.S_ISDIR(st.st_mode):
            raise ScriptError("a folder, not a controller script file", str(path))
        if not stat.S_ISREG(st.st_mode):
            raise ScriptError("not a regular file (a FIFO, a device or a socket is not read)", str(path))
        if st.st_size > MAX_SCRIPT_BYTES:
            raise ScriptError(f"{st.st_size} bytes, more than a controller script may hold "
                              f"({MAX_SCRIPT_BYTES // (1024 * 1024)} MiB)", str(path))
        with open(path, "rb") as f:
            data = f.read(MAX_SCRIPT_BYTES + 1)
    except OSError as exc:
        raise ScriptError(f"cannot read controller script: {exc.strerror}", str(path)) from None
    if len(data) > MAX_SCRIPT_BYTES:
        raise ScriptError(f"more than a controller script may hold ({MAX_SCRIPT_BYTES // (1024 * 1024)} MiB)",
                          str(path))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ScriptError(f"not a Python text file (byte {data[exc.start]:#04x} is not UTF-8)",
                          f"{path}:{line}") from None
    # universal newlines, as Path.read_text: line numbers as before
    return text.replace("\r\n", "\n").replace("\r", "\n"), st.st_mtime_ns


def check_controller_class(cls: type, path: Path) -> None:
    """The host calls ``cls()``, ``start()`` and ``step()`` with no arguments, and runs what they do: a class it
    cannot call so (step(self, extra), __init__(self, x)), a start that is no method, or a step that is a generator
    or a coroutine (its body would never run) is a ScriptError at the method's line, when the script loads."""
    for name in ("__init__", "start", "step"):
        raw = inspect.getattr_static(cls, name, None)
        if raw is None or (name == "__init__" and raw is object.__init__):
            continue
        fn = getattr(cls, name)
        where = _def_where(fn, cls, path)
        if not callable(fn):
            raise ScriptError(f"{cls.__name__}.{name} is a {type(fn).__name__}, not a method", where)
        target = raw.__func__ if isinstance(raw, staticmethod | classmethod) else fn
        if name != "__init__" and (inspect.isgeneratorfunction(target) or inspect.iscoroutinefunction(target)
                                   or inspect.isasyncgenfunction(target)):
            kind = "a generator (it has `yield`)" if inspect.isgeneratorfunction(target) else "async"
            raise ScriptError(f"{cls.__name__}.{name}() is {kind}: the host calls it and would never run its body; "
                              "make it a plain method", where)
        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):     # a builtin or C callable: nothing to check
            continue
        try:
            if isinstance(raw, staticmethod | classmethod):
                sig.bind()
            else:
                sig.bind(None)               # self
        except TypeError:
            shown = "__init__" if name == "__init__" else f"{name}()"
            raise ScriptError(f"{cls.__name__}.{shown} takes arguments {sig}, but the host calls it with none "
                              f"(params: from the launch file are set as attributes after __init__)",
                              where) from None


def _def_where(fn: Any, cls: type, path: Path) -> str:
    code = getattr(getattr(fn, "__func__", fn), "__code__", None)
    if code is not None and code.co_filename == str(path):
        return f"{path}:{code.co_firstlineno}"
    return _class_where(cls, path)


def _class_where(cls: type, path: Path) -> str:
    try:
        return f"{path}:{inspect.getsourcelines(cls)[1]}"
    except (OSError, TypeError):
        return f"{path}:1"
