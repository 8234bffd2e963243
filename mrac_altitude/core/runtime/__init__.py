"""
ROS-free runtimes of the nodes: the rules a node applies per message, as plain classes.

A node reads its parameters into a config, feeds what it receives (plain
floats, ENU as on the topics, stamps in ns) to its runtime, and publishes what
the runtime returns.  Clocks are injected (callables), so a runtime can be
driven from recorded data as well as by a node.
"""
