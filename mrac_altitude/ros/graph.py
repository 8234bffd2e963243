"""What a node's publishers see on the graph (for the plant's start-up wait)."""

from .topics import RECORDER_READY


class PublisherGraph:
    """The graph as core.runtime.plant.StartWait asks about it, for ``node``'s publishers."""

    def __init__(self, node, state_publisher) -> None:
        """Ask about ``node``'s publishers; ``state_publisher`` is the one flights wait on."""
        self.node = node
        self.state_publisher = state_publisher

    def state_subscribers(self) -> tuple:
        """Return (topic, matched subscriptions) of the state publisher."""
        pub = self.state_publisher
        return pub.topic_name, pub.get_subscription_count()

    def unmatched(self) -> list:
        """Return [(topic, subscribers on the graph not matched yet)] of every publisher."""
        out = []
        for pub in self.node.publishers:
            on_graph = self.node.count_subscribers(pub.topic_name)
            if on_graph > pub.get_subscription_count():
                out.append((pub.topic_name, on_graph - pub.get_subscription_count()))
        return out

    def recorder_on_graph(self) -> bool:
        """Return True while a recorder (a publisher of recorder/ready) is on the graph."""
        node = self.node
        return node.count_publishers(node.resolve_topic_name(RECORDER_READY)) > 0
