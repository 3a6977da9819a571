"""ros/interfaces.py: the event handlers rclpy gave an entity are taken off the node's waitables and destroyed,
once; nothing to do for a missing entity."""
from __future__ import annotations

from metric_planner_ros.ros.interfaces import drop_event_handlers, no_publisher_events, no_subscription_events


class Handler:
    def __init__(self):
        self.destroyed = 0

    def destroy(self):
        self.destroyed += 1


class Node:
    def __init__(self, waitables):
        self.waitables = list(waitables)

    def remove_waitable(self, w):
        self.waitables.remove(w)          # raises if it is not there: a second removal would be a bug


class Entity:
    def __init__(self, handlers):
        self.event_handlers = handlers


def test_handlers_are_removed_from_the_node_and_destroyed_once():
    hs = [Handler(), Handler()]
    other = Handler()
    node, entity = Node(hs + [other]), Entity(list(hs))
    assert drop_event_handlers(node, entity) == 2
    assert node.waitables == [other] and [h.destroyed for h in hs] == [1, 1] and entity.event_handlers == []
    assert drop_event_handlers(node, entity) == 0 and node.waitables == [other]
    assert drop_event_handlers(node, None) == 0


def test_the_event_callbacks_ask_for_no_default_handlers():
    assert no_publisher_events().use_default_callbacks is False
    assert no_subscription_events().use_default_callbacks is False
