"""Who sent a running goal, and whether they are still there: the table stops when its goal's sender is gone."""

from __future__ import annotations

__all__ = ["Senders"]


class Senders:
    """Who sent a running goal: the node named in its client field, else the feedback subscribers at acceptance.

    The subscribers are endpoint ids (a subscription is known before its node's name is). Gone only
    after having been seen: a sender not yet discovered is not a sender that died.
    """

    def __init__(self, client, subscribers):
        self.client = client
        self.subscribers = set(subscribers)
        self.seen = False

    def gone(self, nodes, subscribers):
        """True once the senders have been seen and none of them is left.

        nodes: fully qualified names of the nodes in the graph; subscribers: ids of the endpoints now
        subscribed to the action's feedback.
        """
        if self.client:
            present = self.client in nodes
        else:
            if not self.subscribers:
                self.subscribers = set(subscribers)
            present = bool(self.subscribers & set(subscribers))
        self.seen = self.seen or present
        return self.seen and not present

    def __str__(self):
        if self.client:
            return f"the goal's client {self.client} left the ROS graph"
        return f"the {len(self.subscribers)} subscriber(s) of the goal's feedback at acceptance left the ROS graph"
