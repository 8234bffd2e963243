"""
The one way every executable of the package runs its node (or nodes).

Every executable spins on rclpy's EventsExecutor by default; ``--executor
single`` on its command line (or ``MRAC_ALTITUDE_EXECUTOR=single`` in the
environment) falls back to rclpy's SingleThreadedExecutor.

Why the EventsExecutor once stalled the loop, and how this module avoids it:
in the pinned rclpy (7.1.x wheels) ``EventsExecutor.spin()`` and
``spin_once()`` *without a timeout* block in ``EventsQueue::Run()``, which waits
on a condition variable until ``steady_clock::time_point::max()``; in this
build that wait never wakes for the events other threads queue (a timer's
expiry from the timers thread, a message from the rmw listener).  rclpy.spin()
calls ``spin_once()`` without a timeout, so a node spun that way ran the
callbacks already queued at start (the plant logged "ready" and even
published its first sample) and then nothing: no answer, no retry timer, no
SIGTERM.  Reproduced with one node and one 20 ms timer: 0 calls in 4 s with
``spin()``, 50 per second with ``spin_once(timeout_sec=1.0)``.  Spinning in
bounded slices (``spin_until_future_complete`` on a future that never
completes, ``SPIN_SLICE_S`` at a time) avoids the unbounded wait and still
runs every ready callback inside one C++ call.
"""

import faulthandler
import os
import signal
import sys
import traceback
from typing import Callable, List, Optional, Sequence, Tuple, Union

import rclpy
from rclpy._rclpy_pybind11 import InvalidHandle, RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..ros.middleware import use_package_dds_profile

EXIT_COULD_NOT_START = 1
"""Exit code of a node that could not start (unwritable output, missing resource)."""
EXIT_BAD_INPUT = 2
"""Exit code of a node refused at start for bad input (a parameter, a scenario file)."""
EXIT_CRASHED = 1
"""Exit code after an unexpected exception in a callback (logged with its traceback)."""

EXECUTORS = ('events', 'single')
"""Names accepted by ``--executor``: rclpy's EventsExecutor or SingleThreadedExecutor."""
DEFAULT_EXECUTOR = 'events'
EXECUTOR_ENV = 'MRAC_ALTITUDE_EXECUTOR'
"""Environment variable choosing the executor when ``--executor`` is not given."""
SPIN_SLICE_S = 0.5
"""Longest single wait of the EventsExecutor (s); see the module docstring."""
STACK_DUMP_SIGNAL = signal.SIGUSR1
"""Signal on which a running node prints every thread's Python stack to stderr."""


class NodeStartError(RuntimeError):
    """
    A node that cannot start: logged as one line, no traceback, exit ``code``.

    ``code`` is EXIT_BAD_INPUT (2) for bad input the user can fix (a parameter,
    a scenario) and EXIT_COULD_NOT_START (1) for anything else.
    """

    def __init__(self, message: str, code: int = EXIT_COULD_NOT_START) -> None:
        """Carry the one-line reason and the exit code."""
        super().__init__(message)
        self.code = int(code)


class _StopRequest:
    """
    A stop asked for by SIGINT, SIGTERM or finish(): the spin loop ends at the next slice.

    rclpy's own signal handlers shut the context down at once, while the executor
    may still run callbacks: a timer or a subscription then published on an
    invalid context and the executor logged ``[FATAL] Exception in 'timers'
    callback: Failed to publish: publisher's context is invalid`` with a
    traceback on every Ctrl-C of a real-time plant.  So rclpy is started without
    them; the package's handlers only ask for a stop, the spin loop returns,
    and run() shuts the executor, the nodes and then the context down in order.
    """

    def __init__(self) -> None:
        """No stop asked for yet."""
        self.asked = False
        self.wake: Optional[Future] = None

    def ask(self) -> None:
        """Ask for a stop; wake the executor's current wait if there is one."""
        self.asked = True
        wake = self.wake
        if wake is not None and not wake.done():
            wake.set_result(None)


STOP = _StopRequest()
"""The process's one stop request (a process spins one executor)."""


def _ask_stop(signum, frame) -> None:
    """Signal handler of SIGINT and SIGTERM: ask the spin loop to return."""
    STOP.ask()


def split_executor_option(args: Optional[Sequence[str]]) -> Tuple[str, Optional[List[str]]]:
    """
    Take ``--executor NAME`` (or ``--executor=NAME``) out of the command line.

    Only the part before ``--ros-args`` is searched.  Returns the executor name
    (default: $MRAC_ALTITUDE_EXECUTOR, else 'events') and the remaining arguments
    (None stays None: rclpy then reads sys.argv, from which the option is removed).
    """
    source = list(args) if args is not None else None
    argv = source if source is not None else sys.argv
    name = os.environ.get(EXECUTOR_ENV, '') or DEFAULT_EXECUTOR
    end = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    rest, i = [], 0
    while i < len(argv):
        arg = argv[i]
        if i < end and arg == '--executor' and i + 1 < end:
            name = argv[i + 1]
            i += 2
            continue
        if i < end and arg.startswith('--executor='):
            name = arg.split('=', 1)[1]
            i += 1
            continue
        rest.append(arg)
        i += 1
    if source is None:
        sys.argv[:] = rest
        return name, None
    return name, rest


def make_executor(name: str, context=None):
    """Return rclpy's EventsExecutor ('events') or SingleThreadedExecutor ('single')."""
    if name == 'single':
        return SingleThreadedExecutor(context=context)
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    raise NodeStartError(f"--executor must be one of {', '.join(EXECUTORS)}, got {name!r}",
                         EXIT_BAD_INPUT)


def spin_nodes(executor, nodes: Sequence[Node]) -> None:
    """Spin ``nodes`` on ``executor`` until its context shuts down (never an unbounded wait)."""
    for node in nodes:
        executor.add_node(node)
    context = executor.context
    if isinstance(executor, SingleThreadedExecutor):
        while context.ok() and not STOP.asked:
            executor.spin_once(timeout_sec=SPIN_SLICE_S)
        return
    while context.ok() and not STOP.asked:
        # Completed by a stop request (finish(), a signal): the wait returns at once.
        STOP.wake = Future(executor=executor)
        executor.spin_until_future_complete(STOP.wake, timeout_sec=SPIN_SLICE_S)


def finish(node: Node, code: int = 0) -> None:
    """
    End the process's job from inside a callback: run() returns ``code``.

    Asks the spin loop to stop (``STOP``), so every node spun with it (the
    composed loop) stops after the current callback, and run() then shuts the
    context down; unlike raising SystemExit from a callback, no executor logs
    it as a failed callback.
    """
    if getattr(node, 'exit_code', None) is None:
        node.exit_code = int(code)
    STOP.ask()


def _shutdown_race(exc: BaseException) -> bool:
    """Return True for the errors a shutdown racing the executor raises (context gone)."""
    return isinstance(exc, (RCLError, InvalidHandle)) and not rclpy.ok()


def _exit_code(nodes: Sequence[Node]) -> int:
    """Return the first code a node gave to finish(), else 0."""
    codes = [n.exit_code for n in nodes if getattr(n, 'exit_code', None) is not None]
    return codes[0] if codes else 0


MakeNodes = Callable[[], Union[Node, Sequence[Node]]]


def run(make_node: MakeNodes, args: Optional[List[str]] = None,
        name: str = 'node') -> int:
    """
    Init rclpy, spin the node(s) until Ctrl-C, SIGTERM or shutdown, clean up; exit code.

    ``make_node`` returns one node or a sequence of nodes (the composed loop):
    all are spun on one executor.  A node ends its job with finish(node, code)
    (or by raising SystemExit(code) from a callback).  NodeStartError from construction is
    logged as one line and gives its code.  The errors of a shutdown racing the
    executor (RCLError / InvalidHandle once the context is no longer valid)
    are a normal stop; any other exception is logged with its traceback and
    gives EXIT_CRASHED.  Afterwards every node's ``destroy_node()`` runs, then
    its ``close()`` if it has one (e.g. the recorder's bag), then
    ``rclpy.try_shutdown()``.
    """
    executor_name, args = split_executor_option(args)
    STOP.asked, STOP.wake = False, None         # a process may run more than once (tests)
    # rclpy's handlers are off (rclpy.init below): these only ask for a stop (_StopRequest);
    # the caller's come back when run() returns.
    previous = {sig: signal.signal(sig, _ask_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(make_node, args, name, executor_name)
    finally:
        for sig, handler in previous.items():
            if handler is not None:         # None: installed outside Python, left alone
                signal.signal(sig, handler)


def _run(make_node: MakeNodes, args: Optional[List[str]], name: str,
         executor_name: str) -> int:
    """Run the node(s) with the package's signal handlers installed (run())."""
    # `kill -USR1 PID` prints where every thread is, even inside a blocked C call.
    faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True, chain=False)
    logger = rclpy.logging.get_logger(name)
    use_package_dds_profile()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:         # e.g. a malformed -p or remapping rule
        logger.error(f'bad command line: {str(exc).splitlines()[0]}')
        return EXIT_BAD_INPUT
    nodes: List[Node] = []
    executor = None
    code = 0
    try:
        executor = make_executor(executor_name)
        made = make_node()
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        spin_nodes(executor, nodes)
        code = _exit_code(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = _exit_code(nodes)
    except SystemExit as exc:
        code = int(exc.code or 0)
    except NodeStartError as exc:
        logger.error(str(exc))
        code = exc.code
    except Exception as exc:  # noqa: B902 - anything else is logged, never swallowed
        if not _shutdown_race(exc):
            logger.fatal(f'stopped by an unexpected error: {exc!r}\n'
                         + traceback.format_exc())
            code = EXIT_CRASHED
    finally:
        try:
            if executor is not None:
                executor.shutdown()
            for node in nodes:
                try:
                    node.destroy_node()
                finally:
                    close = getattr(node, 'close', None)
                    if callable(close):
                        close()
        finally:
            rclpy.try_shutdown()
    return code
