"""The one way every executable of the package runs its node."""

import signal
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


EXIT_COULD_NOT_START = 1
"""Exit code of a node that could not start (unwritable output, missing resource)."""
EXIT_BAD_INPUT = 2
"""Exit code of a node refused at start for bad input (a parameter, a scenario file)."""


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


def _sigint_only_shuts_down(signum, frame) -> None:
    """Let SIGINT only shut rclpy down (its handler chains here), never raise mid-callback."""


def run(make_node: Callable[[], Node], args: Optional[List[str]] = None,
        name: str = 'node') -> int:
    """
    Init rclpy, spin the node until Ctrl-C, SIGTERM or shutdown, clean up; exit code.

    A node may end its job by raising SystemExit(code) from a callback.  After
    spinning, ``destroy_node()`` runs, then the node's ``close()`` if it has one
    (e.g. the recorder's bag), then ``rclpy.try_shutdown()``.
    """
    # Installed before rclpy.init, whose handler shuts the context down and then
    # chains here instead of raising KeyboardInterrupt inside a callback.
    signal.signal(signal.SIGINT, _sigint_only_shuts_down)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = int(exc.code or 0)
    except NodeStartError as exc:
        rclpy.logging.get_logger(name).error(str(exc))
        code = exc.code
    except Exception:  # noqa: B902
        # A shutdown racing the executor (seen under load: RCLError 'context is not
        # valid', or a failed take during teardown) is a normal stop, not a failure.
        if rclpy.ok():
            raise
    finally:
        try:
            if node is not None:
                node.destroy_node()
        finally:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            rclpy.try_shutdown()
    return code
