"""The node base class and ``main()``: spin until done, stop cleanly on signals, exit codes.

:func:`spin_main`: the Jazzy idiom (``rclpy.init``, spin in ``try``, catch
``KeyboardInterrupt``/``ExternalShutdownException``, ``finally: destroy_node(); try_shutdown()``),
with its own SIGINT/SIGTERM/SIGHUP handling: a signal only sets a stop flag, the spin loop then ends
between callbacks and ROS is shut down after ``close()``. (rclpy's default handler shuts the context down at
once, so a callback that is publishing at that moment fails: FATAL "Exception in '...' callback".)

**A node ends on a signal even when its main thread is stuck in C** (:class:`SignalThread`). A Python
signal handler runs only when the main thread comes back to the interpreter, so a ``spin_once``, a
callback or a teardown that never returns from C (rclpy, Fast DDS, a ctypes or I/O call) used to make a
node deaf to SIGINT and SIGTERM until the launcher's SIGKILL. Instead:

- SIGINT, SIGTERM and SIGHUP are blocked in the main thread before any other thread exists (rcl's and
  Fast DDS's threads inherit the mask) and taken by a thread of their own (``sigtimedwait``), which
  needs nothing from the main thread. It sets the stop flag, as the handler did.
- If the spin loop has not ended :data:`STOP_GRACE_S` after the first signal (at once after a second
  SIGINT/SIGTERM: "stop now"; SIGHUP, which the kernel may repeat, never counts as a second one), that
  thread writes the Python stack of every thread to stderr, runs the node's ``close()`` itself — once:
  a lock shared with the normal path, so the learner still saves what it has learnt — and ends the
  process with the node's exit code (``os._exit``: the stuck ROS teardown is skipped). A ``close()``
  that hangs there too is ended after :data:`FORCED_CLOSE_S` (stacks, exit 1).
- Its limit: a main thread stuck in C *while holding the GIL* stops every Python thread, this one
  included. rclpy's pybind code releases the GIL while ``spin_once`` waits, but not in ``publish`` or
  the ``destroy_*`` calls (Jazzy's ``publisher.cpp``, ``destroyable.cpp``): a publish stuck inside Fast
  DDS is such a case, and so is a stuck teardown. Then only native code runs: the teardown guard below
  (native, armed before the teardown, so it covers that case), ``SIGUSR1`` (``faulthandler``: every
  thread's Python stack on stderr, at any time; ``rlga launch`` sends it before its SIGKILL) and SIGKILL.
- ``close()`` itself is never interrupted (data already learnt must never be lost); after it, the ROS
  teardown is guarded by :func:`_guard_teardown`.

Cost: the signal thread wakes 4 times a second; an idle lock-step sim used 0.08 s CPU in 30 s against
0.07 s before (``/proc/PID/stat``, 10 ms ticks; the run is in docs/ARCHITECTURE.md, "Faults").

Why not the alternatives: a second Python handler or ``threading.Timer`` needs the main thread or the
GIL (the teardown guard was such a timer and did not fire in the failure it was written for); rclpy's
own handlers (``SignalHandlerOptions.NO`` here) shut the context down under running callbacks.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .. import procs
from ..core import exit_codes as ec
from ..core.contract import READY_PREFIX
from ..core.errors import EXIT_BAD_INPUT
from ..core.safe_load import load_yaml_file
from .parameters import ParamError, one_line


class ShellNode(Node):
    """A node with a ``finished`` future (spin until it is done) and a ``close()`` hook for shutdown."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.finished = Future()
        self.exit_code = 0

    def interrupt_code(self) -> int:
        """Exit code when SIGINT/SIGTERM (or the loss of the launcher) stops the node before it finished:
        OK for a node without a goal of its own; the learner says INTERRUPTED while it is learning."""
        return ec.OK

    def finish(self, code: int = 0) -> None:
        self.exit_code = code
        if not self.finished.done():
            self.finished.set_result(code)

    def announce_ready(self, detail: str = "") -> None:
        """The readiness line the launcher waits for (stdout, flushed)."""
        print(f"{READY_PREFIX} {self.get_name()} {detail}".rstrip(), flush=True)

    def close(self) -> bool | None:
        """Called once on the way out (also after SIGINT/SIGTERM, when ROS is already shut down);
        returning False (e.g. a final save failed) makes the exit code FAILURE."""


def make_executor():
    """rclpy's EventsExecutor (much less overhead per message) unless ``RLGA_EXECUTOR=single``."""
    if os.environ.get("RLGA_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor()


class StopOnSignal:
    """SIGINT/SIGTERM → ``stop`` set (and nothing else); a second one raises KeyboardInterrupt.

    SIGHUP (the parent-death signal of :mod:`rlga_ros.procs`, which the kernel may send several times)
    only ever sets ``stop``."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.stop: str = ""
        self._old: dict = {}

    def __enter__(self) -> "StopOnSignal":
        for s in self.SIGNALS:
            self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        if self.stop and signum != signal.SIGHUP:
            raise KeyboardInterrupt
        self.stop = self.stop or signal.Signals(signum).name

    def request(self, why: str) -> None:
        """Stop as on a signal (the parent watch of :mod:`rlga_ros.procs`: the launcher is gone)."""
        if not self.stop:
            sys.stderr.write(f"[{os.path.basename(sys.argv[0])}] {why}: stopping\n")
            self.stop = why

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


#: after the first SIGINT/SIGTERM/SIGHUP, how long the spin loop has to end by itself before the signal
#: thread closes the node and ends the process (the loop checks its stop flag every 0.1 s)
STOP_GRACE_S = 3.0
#: how long ``close()`` may take when the signal thread runs it (the main thread stuck) before the process
#: ends anyway, with exit code 1 (FAILURE) and every thread's stack on stderr
FORCED_CLOSE_S = 30.0
_POLL_S = 0.25  # the signal thread's wake-ups: it also sees a stop requested by the parent watch


class _Closing:
    """``node.close()`` exactly once, from the main thread or the signal thread (whichever comes first;
    the other waits for it), and the exit code it leaves."""

    def __init__(self, node: ShellNode, prog: str):
        self.node, self.prog = node, prog
        self._lock = threading.Lock()
        self._outcome = ""  # "" not yet, "ok", "false" (close() returned False) or "raised"

    def close(self, code: int) -> int:
        with self._lock:
            if not self._outcome:
                try:
                    self._outcome = "false" if self.node.close() is False else "ok"
                except Exception as e:  # closing must not hide the exit path
                    sys.stderr.write(f"{self.prog}: error while closing: {type(e).__name__}: {e}\n")
                    self._outcome = "raised"
        if self._outcome == "false":
            return ec.FAILURE
        if self._outcome == "raised":
            return code or ec.FAILURE
        return code

    def code(self) -> int:
        """The node's exit code now: its own verdict when it finished, else its interrupt code."""
        return self.node.exit_code if self.node.finished.done() else self.node.interrupt_code()


class SignalThread:
    """SIGINT/SIGTERM/SIGHUP for :func:`spin_main`, taken by a thread of their own (module docstring).

    ``stop`` is set by the first of them (or :meth:`request`). While the spin loop runs (between
    :meth:`spinning` and :meth:`closing`), a stop it has not answered within ``grace`` s, or a second
    SIGINT/SIGTERM, makes this thread dump every thread's stack, close the node and exit. Before the
    loop (start-up) a second SIGINT/SIGTERM exits at once with INTERRUPTED (there is nothing to close
    yet); from :meth:`closing` on, signals only set ``stop``: ``close()`` is never interrupted.

    The blocked mask survives fork and exec: a node that ever starts a program must unblock the three
    signals in the child (``preexec_fn``), or that program ignores them. (No node starts one.)
    """

    SIGNALS = StopOnSignal.SIGNALS

    def __init__(self, prog: str, grace: float | None = None):
        self.prog = prog
        self.stop: str = ""
        self.grace = STOP_GRACE_S if grace is None else grace
        self._since = 0.0  # monotonic time of the stop request
        self._urgent = False  # a second SIGINT/SIGTERM: no more grace
        self._phase = "start"  # start -> spin -> closing
        self._closing: _Closing | None = None
        self._over = False
        self._mask: set | None = None

    def __enter__(self) -> "SignalThread":
        # before any other thread starts: every thread created from here on inherits the blocked mask
        self._mask = signal.pthread_sigmask(signal.SIG_BLOCK, self.SIGNALS)
        threading.Thread(target=self._run, name="rlga-signals", daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self._over = True
        if self._mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._mask)

    def request(self, why: str) -> None:
        """Stop as on a signal (the parent watch of :mod:`rlga_ros.procs`: the launcher is gone)."""
        if not self.stop:
            sys.stderr.write(f"[{os.path.basename(sys.argv[0])}] {why}: stopping\n")
            self._stopping(why)

    def spinning(self, closing: _Closing) -> None:
        """The spin loop starts: from now on a stop it does not answer is forced (a stop that came during
        start-up gets its grace period from here: the loop has not had a chance to see it yet)."""
        if self.stop:
            self._since = time.monotonic()
        self._closing, self._phase = closing, "spin"

    def closing(self) -> None:
        """The spin loop has ended: the main thread closes the node itself."""
        self._phase = "closing"

    def _stopping(self, why: str) -> None:
        self._since = time.monotonic()
        self.stop = why

    def _run(self) -> None:
        while not self._over:
            try:
                self._step()
            except Exception as e:  # this thread must outlive anything: it is the node's only ear
                sys.stderr.write(f"[{self.prog}] signal thread: {type(e).__name__}: {e}\n")
                time.sleep(_POLL_S)

    def _step(self) -> None:
        # the GIL is free meanwhile. After SIGSTOP/SIGCONT the wait can return a siginfo of signal 0
        # (seen in test_sigstop_of_the_sim_only_pauses_lockstep_learning): only our signals count
        info = signal.sigtimedwait(self.SIGNALS, _POLL_S)
        signo = info.si_signo if info is not None else 0
        if signo in self.SIGNALS:
            if not self.stop:
                self._stopping(signal.Signals(signo).name)
            elif signo != signal.SIGHUP:
                self._urgent = True
        if not self.stop or self._over:
            return
        if self._phase == "start" and self._urgent:
            sys.stderr.write(f"[{self.prog}] {self.stop} and a second signal during start-up; the stacks:\n")
            faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
            self._exit(ec.INTERRUPTED, "exiting (nothing to close yet)")
        elif self._phase == "spin" and (self._urgent or time.monotonic() - self._since >= self.grace):
            self._force(self._closing)

    def _force(self, closing: _Closing) -> None:
        """The main thread did not end the spin loop: stacks, close() from here, exit with the node's code."""
        waited = time.monotonic() - self._since
        sys.stderr.write(
            f"[{self.prog}] {self.stop}: the spin loop has not ended {waited:.1f} s later (the main thread is "
            "stuck, e.g. in rclpy or DDS); the stack of every thread, then close() from the signal thread:\n"
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        _exit_later(FORCED_CLOSE_S, ec.FAILURE, stacks=True)  # a close() that hangs as well
        code = closing.close(closing.code())
        self._exit(code, f"closed by the signal thread: exiting with code {ec.describe(code)}")

    def _exit(self, code: int, why: str) -> None:
        sys.stderr.write(f"[{self.prog}] {why}\n")
        _flush_and_exit(code)


def _flush_and_exit(code: int) -> None:
    """``os._exit(code)`` after flushing stdout and stderr (``os._exit`` does not; the last lines say why)."""
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def spin_main(factory: Callable[[], ShellNode], args: list[str] | None = None, prog: str = "node") -> int:
    """The Jazzy main() idiom around a :class:`ShellNode`; returns the process exit code.

    SIGINT/SIGTERM end the spin loop between callbacks (:class:`SignalThread`), then ``close()`` runs
    and ROS shuts down: no callback ever publishes on a context that is already shut down. A loop that
    does not end within :data:`STOP_GRACE_S` is ended by the signal thread (module docstring).
    """
    # SIGUSR1: every thread's Python stack on stderr, from a C handler (works while the main thread is
    # stuck, even holding the GIL): `kill -USR1 PID` for any node that seems hung
    faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True)
    with SignalThread(prog) as signals:
        procs.watch_parent(signals.request)  # started by rlga launch: never outlive it
        try:
            check_params_files(sys.argv if args is None else args)
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except ParamError as e:
            sys.stderr.write(f"{prog}: error: {one_line(e)}\n")
            return EXIT_BAD_INPUT
        except RuntimeError as e:  # rclpy's RCLError: an unparsable -p rule or --params-file
            if not any(w in str(e) for w in ("arguments", "params file", "parameter override", "parse")):
                raise
            sys.stderr.write(f"{prog}: error: bad ROS arguments: {one_line(e)}\n")
            return EXIT_BAD_INPUT
        return _spin(factory, prog, signals)


def check_params_files(argv: list[str]) -> None:
    """Every ``--params-file F`` after ``--ros-args`` read with the core's caps (size, aliases, depth)
    and required to be a mapping, before rcl parses it: rcl's own parser has no such limits."""
    if "--ros-args" not in argv:
        return
    rest = argv[argv.index("--ros-args") + 1 :]
    for i, a in enumerate(rest):
        if a == "--params-file" and i + 1 < len(rest):
            load_yaml_file(rest[i + 1], what="--params-file", expect=dict, error=ParamError)


def _spin(factory: Callable[[], ShellNode], prog: str, signals: SignalThread) -> int:
    node = None
    closing = None
    code = 0
    try:
        node = factory()
        closing = _Closing(node, prog)
        executor = make_executor()
        executor.add_node(node)
        injected_hang(node, prog, "callback")
        # start-up's objects (modules, maps, SOM, compiled kernels) out of the collector's way: its full
        # passes during the run then walk only what the run allocates
        gc.freeze()
        prof = _profiler(prog)
        down: list[bool] = []  # the context was shut down (cheaper per event than context.ok())
        executor.context.on_shutdown(lambda: down.append(True))
        signals.spinning(closing)
        try:
            # spin_once in a loop: EventsExecutor.spin_until_future_complete hangs in Jazzy's rclpy 7.1
            while not signals.stop and not node.finished.done() and not down:
                executor.spin_once(timeout_sec=0.1)
        finally:
            signals.closing()
            if prof is not None:
                prof()
        code = closing.code()
    except ParamError as e:
        sys.stderr.write(f"{prog}: error: {one_line(e)}\n")
        code = EXIT_BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = node.interrupt_code() if node is not None else ec.INTERRUPTED
    except RuntimeError:
        # An external shutdown of the context (not by our signals, which only stop the loop) can make
        # EventsExecutor (rclpy 7.1) raise a pybind conversion error from spin_once: that is a normal
        # shutdown, anything else is not.
        if rclpy.ok():
            raise
        code = node.interrupt_code() if node is not None else ec.OK
    finally:
        signals.closing()
        if closing is not None:
            code = closing.close(code)
            _guard_teardown(prog, code)
            injected_hang(node, prog, "teardown")
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _profiler(prog: str):
    """``RLGA_PROFILE=DIR``: cProfile the spin loop (every callback) in thread CPU time, written to
    ``DIR/<prog>-<pid>.prof`` when it ends; returns the function that writes it (None without the variable).

    Why: the graph's CPU per cycle is split over three processes; ``rlga bench-graph --profile DIR``
    sets the variable for the nodes and prints where each process's time goes (docs/TOPICS.md)."""
    out = os.environ.get("RLGA_PROFILE", "").strip()
    if not out:
        return None
    import cProfile
    import time

    prof = cProfile.Profile(time.thread_time_ns, 1e-9)  # CPU of this thread: idle waits cost nothing
    prof.enable()

    def stop() -> None:
        prof.disable()
        try:
            os.makedirs(out, exist_ok=True)
            prof.dump_stats(os.path.join(out, f"{prog}-{os.getpid()}.prof"))
        except OSError as e:
            sys.stderr.write(f"[{prog}] RLGA_PROFILE: cannot write the profile to {out}: {e}\n")

    return stop


#: after ``close()``, the longest the ROS teardown (destroy_node, rclpy shutdown, interpreter exit) may take
TEARDOWN_S = 5.0


def _guard_teardown(prog: str, code: int) -> None:
    """Exit hard with ``code`` if the ROS teardown hangs, with every thread's stack on stderr.

    Why: ``close()`` has already saved or closed what the node owns. Rarely the DDS teardown that
    follows never returns (seen twice in the test suite: a sim that had printed its summary was still
    alive 15 s after SIGINT and 3 s after SIGTERM, and was SIGKILLed). Two levels, because a teardown
    stuck in C may hold the GIL: a Python timer at :data:`TEARDOWN_S` (says so, dumps the stacks, exits),
    and native ones 1 s later that need no GIL (``faulthandler``'s watchdog thread writes the stacks,
    a POSIX timer calls ``_exit(code)``). Before, the guard was the Python timer alone, which did not fire.
    """

    def hung() -> None:
        sys.stderr.write(f"[{prog}] ROS teardown still running {TEARDOWN_S:g} s after close(): exiting\n")
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        _flush_and_exit(code)

    t = threading.Timer(TEARDOWN_S, hung)
    t.daemon = True
    t.start()
    _exit_later(TEARDOWN_S + 1.0, code, stacks=True)


def _exit_later(seconds: float, code: int, stacks: bool = False) -> None:
    """``_exit(code)`` after ``seconds`` from native code that needs neither the main thread nor the GIL
    (and, with ``stacks``, every thread's Python stack on stderr 0.5 s before, by ``faulthandler``).

    The exit is a POSIX timer (``timer_create``, ``SIGEV_THREAD``) whose notify function is libc's
    ``_exit`` and whose ``sigval`` is the code: on Linux (x86-64 and aarch64 alike) the one-word union
    is passed as the first integer argument. Where that is unavailable, faulthandler's own
    ``exit=True`` (exit code 1) takes its place. The timer is never cancelled: the process ends first.
    """
    if stacks:
        faulthandler.dump_traceback_later(max(seconds - 0.5, 0.1), file=sys.stderr)
    if not _posix_exit_timer(seconds, code):
        faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)


_timers: list = []  # the armed timers' ctypes objects, alive until the process ends


def _posix_exit_timer(seconds: float, code: int) -> bool:
    import ctypes

    class _Sigevent(ctypes.Structure):  # glibc's struct sigevent (64 bytes)
        _fields_ = [
            ("value", ctypes.c_void_p),
            ("signo", ctypes.c_int),
            ("notify", ctypes.c_int),
            ("function", ctypes.c_void_p),
            ("attributes", ctypes.c_void_p),
            ("pad", ctypes.c_int * 8),
        ]

    class _Timespec(ctypes.Structure):
        _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]

    class _Itimerspec(ctypes.Structure):
        _fields_ = [("interval", _Timespec), ("value", _Timespec)]

    sigev_thread, clock_monotonic = 2, 1
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        create, settime = libc.timer_create, libc.timer_settime
        ev = _Sigevent(value=code & 0xFF, notify=sigev_thread, function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
    except (OSError, AttributeError):
        return False
    tid = ctypes.c_void_p()
    if create(clock_monotonic, ctypes.byref(ev), ctypes.byref(tid)) != 0:
        return False
    whole = int(seconds)
    spec = _Itimerspec(value=_Timespec(whole, int((seconds - whole) * 1e9)))
    if settime(tid, 0, ctypes.byref(spec), None) != 0:
        return False
    _timers.append((ev, tid, spec))
    return True


#: test-only fault injection (never set outside tests): ``NODE:WHERE[:FILE]`` makes node NODE (its
#: ``prog`` name) block forever in C. WHERE: ``callback`` — a timer callback calls ``pthread_mutex_lock``
#: on a locked mutex through ctypes (the GIL released, as a publish stuck in Fast DDS);
#: ``callback-gil`` — the same holding the GIL (``ctypes.PyDLL``); ``teardown-gil`` — the same after
#: ``close()``, in the ROS teardown. With FILE, the callback blocks only once FILE exists (polled).
TEST_HANG_ENV = "RLGA_TEST_HANG"


def injected_hang(node: ShellNode, prog: str, where: str) -> None:
    """The ``RLGA_TEST_HANG`` fault injection point ``where`` ("callback" or "teardown") of node ``prog``."""
    spec = os.environ.get(TEST_HANG_ENV, "")
    if not spec:
        return
    name, _, rest = spec.partition(":")
    kind, _, trigger = rest.partition(":")
    if name != prog or not kind.startswith(where):
        return
    import ctypes

    lib = ctypes.PyDLL(None) if kind.endswith("-gil") else ctypes.CDLL(None)
    mutex = ctypes.create_string_buffer(64)  # a pthread_mutex_t (40 bytes on x86-64), zero = unlocked

    def block() -> None:
        lib.pthread_mutex_lock(mutex)
        sys.stderr.write(f"[{prog}] {TEST_HANG_ENV}={spec}: blocking forever in pthread_mutex_lock\n")
        sys.stderr.flush()
        lib.pthread_mutex_lock(mutex)  # the second lock of a normal mutex never returns

    if where == "teardown":
        block()
        return
    from rclpy.clock import Clock, ClockType

    def tick() -> None:
        if not trigger or os.path.exists(trigger):
            timer.cancel()
            block()

    timer = node.create_timer(0.1, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
