"""The node base class and ``main()``: spin until done, stop cleanly on signals, exit codes.

:func:`spin_main`: the Jazzy idiom (``rclpy.init``, spin in ``try``, catch
``KeyboardInterrupt``/``ExternalShutdownException``, ``finally: destroy_node(); try_shutdown()``),
with its own SIGINT/SIGTERM handling: a signal only sets a stop flag, the spin loop then ends between
callbacks and ROS is shut down after ``close()``. (rclpy's default handler shuts the context down at
once, so a callback that is publishing at that moment fails: FATAL "Exception in '...' callback".)
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading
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


def spin_main(factory: Callable[[], ShellNode], args: list[str] | None = None, prog: str = "node") -> int:
    """The Jazzy main() idiom around a :class:`ShellNode`; returns the process exit code.

    SIGINT/SIGTERM end the spin loop between callbacks (:class:`StopOnSignal`), then ``close()`` runs
    and ROS shuts down: no callback ever publishes on a context that is already shut down.
    """
    with StopOnSignal() as signals:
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


def _spin(factory: Callable[[], ShellNode], prog: str, signals: StopOnSignal) -> int:
    node = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        # start-up's objects (modules, maps, SOM, compiled kernels) out of the collector's way: its full
        # passes during the run then walk only what the run allocates
        gc.freeze()
        prof = _profiler(prog)
        down: list[bool] = []  # the context was shut down (cheaper per event than context.ok())
        executor.context.on_shutdown(lambda: down.append(True))
        try:
            # spin_once in a loop: EventsExecutor.spin_until_future_complete hangs in Jazzy's rclpy 7.1
            while not signals.stop and not node.finished.done() and not down:
                executor.spin_once(timeout_sec=0.1)
        finally:
            if prof is not None:
                prof()
        code = node.exit_code if node.finished.done() else node.interrupt_code()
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
        if node is not None:
            try:
                if node.close() is False:
                    code = ec.FAILURE
            except Exception as e:  # closing must not hide the exit path
                sys.stderr.write(f"{prog}: error while closing: {type(e).__name__}: {e}\n")
                code = code or ec.FAILURE
            _guard_teardown(prog, code)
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
    """Exit hard with ``code`` if the ROS teardown hangs.

    Why: ``close()`` has already saved or closed what the node owns. Very rarely the DDS teardown that
    follows never returns (seen once in the test suite: a realtime sim that had printed its summary was
    still alive 15 s after SIGINT and 3 s after SIGTERM, and was SIGKILLed). With this guard such a node
    ends on its own, with its own exit code, and loses nothing.
    """

    def hung() -> None:
        sys.stderr.write(f"[{prog}] ROS teardown still running {TEARDOWN_S:g} s after close(): exiting\n")
        for f in (sys.stdout, sys.stderr):  # os._exit does not flush
            f.flush()
        os._exit(code)

    t = threading.Timer(TEARDOWN_S, hung)
    t.daemon = True
    t.start()
