"""Child processes that cannot outlive their parent: no orphaned node, even after SIGKILL of the launcher.

Two independent mechanisms (ROS-free; used by ``rlga launch``, ``rlga demo`` and the test helpers):

- **In the child, before exec** (:func:`popen_kwargs`): ``prctl(PR_SET_PDEATHSIG, SIGHUP)``, so the
  kernel sends SIGHUP to the child when the thread that started it ends (SIGKILL of the launcher
  included). The nodes stop on it as on Ctrl-C (the recorder closes its bag, the learner saves). It is
  SIGHUP and not SIGTERM because the kernel sends it once per exiting thread of the parent (the child
  is re-parented to the next thread of the dying launcher, and signalled again), while a second
  SIGINT/SIGTERM means "stop now" to a node; repeated SIGHUPs only repeat "stop". (Before Python has
  installed its handler, SIGHUP terminates, as it should.) If the parent died between fork and prctl,
  the child signals itself.
- **In every node** (:func:`watch_parent`, started by ``nodes.spinning.spin_main``): ``RLGA_PARENT_PID``
  names the process that must stay alive; a thread checks it every 0.25 s and when it is gone (or
  the node was re-parented) asks the node to stop, and ends the process after ``grace`` s if the stop
  hangs. This covers what PDEATHSIG does not: a node started through a wrapper, or with an exec
  that clears it.
"""

from __future__ import annotations

import os
import signal
import threading
from typing import Callable

PARENT_ENV = "RLGA_PARENT_PID"
PARENT_DEATH_SIGNAL = signal.SIGHUP
PR_SET_PDEATHSIG = 1
_libc = None


def _load_libc():
    global _libc
    if _libc is None:
        try:
            import ctypes

            _libc = ctypes.CDLL(None, use_errno=True)
            _libc.prctl  # noqa: B018  resolve the symbol now
        except (OSError, AttributeError):
            _libc = False
    return _libc


def set_pdeathsig(sig: int = PARENT_DEATH_SIGNAL) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)`` for the calling process (Linux); False where unavailable."""
    libc = _load_libc()
    return bool(libc) and libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def die_with_parent(sig: int = PARENT_DEATH_SIGNAL) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets ``sig`` when its parent dies (and at once if it already has)."""
    parent = os.getpid()
    _load_libc()  # load libc and resolve prctl now, not in the forked child

    def preexec() -> None:
        set_pdeathsig(sig)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os.kill(os.getpid(), sig)

    return preexec


def popen_kwargs(env: dict | None = None, sig: int = PARENT_DEATH_SIGNAL) -> dict:
    """Keyword arguments for ``subprocess.Popen`` of a node: own session (the caller signals the whole
    group), PDEATHSIG, and ``RLGA_PARENT_PID`` in ``env`` (a copy of it, or of ``os.environ``)."""
    env = dict(os.environ if env is None else env)
    env[PARENT_ENV] = str(os.getpid())
    return {"start_new_session": True, "preexec_fn": die_with_parent(sig), "env": env}


def _alive(pid: int) -> bool:
    """True unless ``pid`` is gone or a zombie (a SIGKILLed launcher not yet reaped is a zombie)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
        return state not in (b"Z", b"X")
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
            return True
        except ProcessLookupError:
            return False
        except PermissionError:
            return True


def watch_parent(
    on_lost: Callable[[str], None], grace: float = 15.0, every: float = 0.25, environ=None
) -> threading.Thread | None:
    """Call ``on_lost(why)`` once when the ``RLGA_PARENT_PID`` process is gone or this process was
    re-parented; ``os._exit(1)`` if it is still running ``grace`` s later. None without the variable."""
    value = (os.environ if environ is None else environ).get(PARENT_ENV, "").strip()
    if not value.isdigit():
        return None
    parent, ppid = int(value), os.getppid()
    set_pdeathsig(PARENT_DEATH_SIGNAL)  # also when started without popen_kwargs (e.g. by a wrapper)

    def run() -> None:
        stop = threading.Event()
        while not stop.wait(every):
            if not _alive(parent):
                why = f"parent process {parent} exited"
            elif os.getppid() != ppid:
                why = f"re-parented (parent {ppid} exited)"
            else:
                continue
            on_lost(why)
            stop.wait(grace)
            os._exit(1)

    t = threading.Thread(target=run, name="parent-watch", daemon=True)
    t.start()
    return t
