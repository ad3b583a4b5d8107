"""Ctrl-C that always stops a run: a SIGINT handler that records the request and raises at safe points.

Why plain Python's SIGINT handling is not enough: CasADi checks for pending signals while it solves
(``casadi::InterruptHandler`` calls ``PyErr_CheckSignals``). When SIGINT arrives during a fatrop/IPOPT
solve of the ``mpc`` planner, Python's default handler raises ``KeyboardInterrupt`` *inside* that
check; CasADi turns it into a failed solve, prints "KeyboardInterrupt" and clears the error, the
planner falls back to its previous plan, and the run goes on to the end with exit status 0
(measured: 4 of 7 SIGINTs at random moments of a ``cosim run -c mpc`` were swallowed this way).

:func:`install` puts a handler in place that records the request and raises ``KeyboardInterrupt``
(as Python's default does, so that ordinary Python code stops at once). If CasADi swallows that
exception, the recorded request remains, and :func:`check` (called once per step of the
co-simulation loop and between the stages of the long commands) raises it again at a safe point.
The handler is inherited by forked worker processes (scenario pool, sweeps).

Worker processes of a pool use :func:`install_for_worker` and run each task inside :func:`task`: an
idle worker only records the signal (raising while it waits for work would kill it and break the
pool), a busy one raises at once, and a task that starts after the signal is skipped. The parent
interrupts its workers with :func:`interrupt_processes`.
"""

from __future__ import annotations

import signal
import threading

_requested = False
_installed = False
_raising = True          # raise at once (False: an idle pool worker only records)


def _handler(signum, frame) -> None:
    global _requested
    _requested = True
    if _raising:
        raise KeyboardInterrupt


def install() -> None:
    """Install the recording SIGINT handler (main thread only; a no-op elsewhere)."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    _installed = True


def ensure_installed() -> None:
    """Install the handler unless someone set a SIGINT handler of their own: called by
    :func:`cosim.runner.run_once`, so worker processes (sweeps) and library callers are covered too.
    The handler behaves as Python's default one (it raises KeyboardInterrupt) and only records more."""
    if _installed or threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        install()


def requested() -> bool:
    """Whether SIGINT arrived since :func:`install` (or the last :func:`reset`)."""
    return _requested


def reset() -> None:
    global _requested
    _requested = False


def check() -> None:
    """Raise ``KeyboardInterrupt`` if SIGINT arrived, also when a C extension swallowed the first one."""
    if _requested:
        raise KeyboardInterrupt


def install_for_worker() -> None:
    """Pool initializer: record SIGINT while idle, raise it inside :func:`task`."""
    global _raising, _requested
    _requested = False
    _raising = False
    install()


def task(fn, *args, **kwargs):
    """Run one pool task: skipped if SIGINT came before it, interruptible while it runs."""
    global _raising
    check()
    _raising = True
    try:
        return fn(*args, **kwargs)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:
        # The error goes back to the parent process pickled; libsumo's exceptions carry SWIG objects that
        # cannot be pickled, so any error that does not pickle travels as a RuntimeError with its text.
        import pickle

        try:
            pickle.dumps(exc)
        except Exception:
            raise RuntimeError(f"{type(exc).__name__}: {exc}") from None
        raise
    finally:
        _raising = False


def interrupt_processes(pids) -> None:
    """Send SIGINT to each of ``pids`` (pool workers) that is still there."""
    import os

    for pid in pids:
        try:
            os.kill(pid, signal.SIGINT)
        except (ProcessLookupError, PermissionError):
            pass
