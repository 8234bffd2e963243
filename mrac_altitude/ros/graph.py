"""What a node's publishers see on the graph (for the plant's start-up wait)."""

from .topics import RECORDER_READY


class PublisherGraph:
    """The graph as core.runtime.plant.StartWait asks about it, for ``node``'s publishers."""

    def __init__(self, node, state_publisher, state_topic: str = '',
                 sensor_publisher=None) -> None:
        """
        Ask about ``node``'s publishers; ``state_publisher`` is the one flights wait on.

        Without one (None: the estimator node publishes the state), flights wait on
        the subscribers of ``state_topic`` on the graph instead, and for a matched
        subscriber (the estimator) of ``sensor_publisher``.
        """
        self.node = node
        self.state_publisher = state_publisher
        self.state_topic = state_topic
        self.sensor_publisher = sensor_publisher

    def state_subscribers(self) -> tuple:
        """Return (topic, matched subscriptions) of the state publisher (or on the graph)."""
        pub = self.state_publisher
        if pub is None:
            topic = self.node.resolve_topic_name(self.state_topic)
            return topic, self.node.count_subscribers(topic)
        return pub.topic_name, pub.get_subscription_count()

    def unmatched(self) -> list:
        """Return [(topic, subscribers on the graph not matched yet)] of every publisher."""
        out = []
        sensors = self.sensor_publisher
        if sensors is not None and sensors.get_subscription_count() == 0:
            out.append((f'{sensors.topic_name} (the estimator)', 1))
        for pub in self.node.publishers:
            on_graph = self.node.count_subscribers(pub.topic_name)
            if on_graph > pub.get_subscription_count():
                out.append((pub.topic_name, on_graph - pub.get_subscription_count()))
        return out

    def recorder_on_graph(self) -> bool:
        """Return True while a recorder (a publisher of recorder/ready) is on the graph."""
        node = self.node
        return node.count_publishers(node.resolve_topic_name(RECORDER_READY)) > 0
