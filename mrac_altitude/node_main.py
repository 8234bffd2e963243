"""The one way every executable of the package runs its node."""

from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def run(make_node: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """Init rclpy, spin the node until Ctrl-C or shutdown, then clean up; exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:          # a node that finished its job (e.g. end of scenario)
        code = int(exc.code or 0)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
