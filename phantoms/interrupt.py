"""Ctrl-C during a long C call: said at once, in one line, by a helper process.

Python runs a signal handler only between bytecodes of the main thread, and a sparse
factorisation (MUMPS, CHOLMOD), a mesh partition or a matrix assembly is one C call that
holds the GIL throughout (measured: a helper *thread* did not run once during a 100 s
factorisation). So ``sonofem`` starts a small watchdog process (:func:`start`) and points
Python's signal wakeup file descriptor at it: the C-level handler writes the signal number
there at once, whatever the main thread is doing. Code about to enter such a call
announces it with :func:`uninterruptible`; on SIGINT inside it the watchdog prints

``sonofem: interrupt: stops after <what> (<expected time>); no output is written``

and the main thread raises ``KeyboardInterrupt`` as soon as the call returns. Elsewhere the
main thread stops within a callback (Newton's and GMRES's monitors are Python), so the
watchdog stays silent. Without :func:`start` (the library used from Python),
:func:`uninterruptible` does nothing.

It lives in ``phantoms`` because every package may import it (as :mod:`phantoms.atomic`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

_CHILD = r"""
import os, select, signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_DFL)
wake, stage, pending = int(sys.argv[1]), "", b""
while True:
    ready = select.select([0, wake], [], [])[0]
    if 0 in ready:  # first: a stage announced just before the signal (its end cannot be
        data = os.read(0, 65536)  # here yet: the main thread is still inside the call)
        if not data:
            break
        lines = (pending + data).split(b"\n")
        pending = lines.pop()
        if lines:
            stage = lines[-1].decode(errors="replace")
    if wake in ready:
        signals = os.read(wake, 512)
        if signal.SIGINT in signals and stage:
            os.write(2, ("sonofem: interrupt: stops after " + stage
                         + "; no output is written\n").encode())
            stage = ""
"""

_state = {"process": None, "wake": None, "depth": 0, "requested": False, "handler": None}


def _on_sigint(signum, frame):
    """Python's default SIGINT behaviour (``KeyboardInterrupt``), remembered first.

    A ``KeyboardInterrupt`` raised inside a PETSc callback (a Newton or GMRES monitor) comes
    out of ``solve`` as a ``PETSc.Error`` under petsc4py 3.22 (Debian 13), no longer as the
    interrupt (petsc4py 3.18); :func:`requested` lets the solvers and the command line tell.
    """
    _state["requested"] = True
    raise KeyboardInterrupt


def requested() -> bool:
    """True once SIGINT arrived while the watchdog runs (between :func:`start` and :func:`stop`)."""
    return bool(_state["requested"])


def start() -> bool:
    """Start the watchdog (main thread of the command line only); False if it cannot run.

    Idempotent. The helper exits when this process closes its pipe (at exit, or when it
    dies), and ignores SIGINT itself (a terminal's Ctrl-C reaches the whole group).
    """
    if _state["process"] is not None:
        return True
    try:
        read_end, write_end = os.pipe()
        os.set_blocking(write_end, False)
        process = subprocess.Popen(
            [sys.executable, "-I", "-S", "-c", _CHILD, str(read_end)], stdin=subprocess.PIPE,
            pass_fds=(read_end,), close_fds=True)
        os.close(read_end)
        signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
        handler = signal.getsignal(signal.SIGINT)
        if handler is signal.default_int_handler:  # not a caller's own handler
            signal.signal(signal.SIGINT, _on_sigint)
    except (OSError, ValueError):  # no fork here, or not the main thread
        return False
    _state.update(process=process, wake=write_end, requested=False,
                  handler=handler if handler is signal.default_int_handler else None)
    return True


def stop(wait: bool = True) -> None:
    """End the watchdog (closes its pipe; the helper exits) and restore the wakeup fd.

    ``wait=False`` (an interrupted command about to exit) kills the helper instead of
    waiting for it to notice the closed pipe.
    """
    process = _state["process"]
    if process is None:
        return
    with contextlib.suppress(ValueError):
        signal.set_wakeup_fd(-1)
        if _state["handler"] is not None and signal.getsignal(signal.SIGINT) is _on_sigint:
            signal.signal(signal.SIGINT, _state["handler"])
    with contextlib.suppress(OSError):
        os.close(_state["wake"])
    with contextlib.suppress(OSError):
        process.stdin.close()
    if not wait:
        with contextlib.suppress(OSError):
            process.kill()
    with contextlib.suppress(subprocess.TimeoutExpired):
        process.wait(timeout=1.0)
    _state.update(process=None, wake=None, depth=0, requested=False, handler=None)


def _say(text: str) -> None:
    process = _state["process"]
    if process is None:
        return
    try:
        process.stdin.write(text.replace("\n", " ").encode() + b"\n")
        process.stdin.flush()
    except (OSError, ValueError):
        _state["process"] = None


@contextlib.contextmanager
def uninterruptible(what: str, expected_s: float | None = None):
    """Announce one C call that Ctrl-C cannot cut short (nested calls: the outer one wins).

    Parameters
    ----------
    what : str
        What runs, e.g. ``"the factorisation of the 149,000-dof tangent"``.
    expected_s : float, optional
        Its expected duration (s), printed with the interrupt line.
    """
    begin(what, expected_s)
    try:
        yield
    finally:
        end()


def begin(what: str, expected_s: float | None = None) -> None:
    """:func:`uninterruptible` for a call whose end is seen elsewhere (a callback)."""
    _state["depth"] += 1
    if _state["depth"] == 1:
        text = what if expected_s is None else f"{what} (expected {_duration(expected_s)})"
        _say(text)


def end() -> None:
    """The call announced by :func:`begin` returned."""
    if _state["depth"] > 0:
        _state["depth"] -= 1
        if _state["depth"] == 0:
            _say("")


def reset() -> None:
    """No call is running (after an interrupt unwound the stack)."""
    if _state["depth"]:
        _state["depth"] = 0
        _say("")


def _duration(seconds: float) -> str:
    if seconds < 1.0:
        return "under 1 s"
    if seconds < 90:
        return f"about {seconds:.0f} s"
    return f"about {seconds / 60:.0f} min"


class Timer:
    """The last duration (s) of a repeated call, to announce the next one's expected time."""

    def __init__(self):
        self.last_s = None
        self._t0 = None

    def begin(self, what: str, estimate_s: float | None = None) -> None:
        """:func:`begin` with the last measured duration (or ``estimate_s`` the first time)."""
        self._t0 = time.perf_counter()
        begin(what, self.last_s if self.last_s is not None else estimate_s)

    def end(self) -> None:
        """:func:`end`, recording the duration."""
        if self._t0 is not None:
            self.last_s = time.perf_counter() - self._t0
            self._t0 = None
            end()
