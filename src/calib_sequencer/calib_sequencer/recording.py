"""The sequencer's recording subscriptions: every recorded topic, raw, into the bag of the run in progress.

The table state is subscribed for good; the raw frames and the other recorded topics (the IMU
streams, temperatures, joints, diagnostics: thousands of messages a second at 1 kHz) only while a
run is open: an idle sequencer taking every one of them cost half a core per rig at 1,000 frames/s
(rclpy's executor's work per message), and the bridge sent each of them once more. They are made as
a goal arrives (arm()), so that they have matched their publishers by the time the run's bag opens,
and the node waits for a first message of each before step 1: the bag holds every stream from the
run's start.
"""

import importlib
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from calib_sequencer.recorder import qos_profile

# Topics recorded besides the raw frames and the table state (which the node also reads), relative to the
# rig's namespace (--rig): a rig records its own streams, never another rig's.
RECORD_PREFIXES = ("imu/",)
RECORD_TOPICS = ("joint_states", "diagnostics")
STREAM_START_S = 2.0   # s a run waits, once open, for a first message of each sensor stream


def _message_class(type_name):
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Recording:
    """One raw subscription per topic (on the io node) feeds both the run's bag and, for some, a handler.

    Messages are written and handled under `lock` (the runner's): the bag holds exactly the frames the
    run counted, which is what lets a replay find a window again after a sensor counter restart.
    """

    def __init__(self, node, io, lock):
        self.node, self.io, self.lock = node, io, lock
        self.files = None            # the RunDirectory of the run in progress
        self.armed = False           # a goal is being prepared: subscribe to the run's topics already
        self.written = set()         # topics with a message in the open run's bag
        self.topics = {}             # absolute topic -> (type name, offered QoS) of every subscribed topic
        self._extra = {}             # topic -> its subscription, of the topics subscribed only during a run
        self._during_runs = {}       # topic -> subscribe()'s arguments, of the node's own run-only topics
        base = node.get_namespace().rstrip("/")
        self.prefixes = tuple(f"{base}/{p}" for p in RECORD_PREFIXES)
        self.names = {f"{base}/{t}" for t in RECORD_TOPICS}

    def subscribe(self, topic, type_name, handler=None, reliable=True, raw_handler=False, during_runs=False):
        """A recorded topic; its messages go to `handler` too (deserialised, or as bytes with raw_handler).

        during_runs: subscribed by discover() once a run opens, dropped again after it."""
        if during_runs:
            self._during_runs[topic] = (type_name, handler, reliable, raw_handler)
            return None
        if topic in self.topics:
            return None
        cls = _message_class(type_name)
        # Deep enough queues for a busy machine: late frames are fine (windows open by sample time), lost are not.
        qos = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)

        def callback(data, topic=topic, cls=cls):
            stamp = self.node.get_clock().now().nanoseconds
            with self.lock:
                files = self.files
                if files is not None and files.recorder.has_topic(topic):
                    files.recorder.write(topic, data, stamp)
                    self.written.add(topic)
                if handler is not None:
                    handler(data if raw_handler else deserialize_message(data, cls))

        offered = self._offered_qos(topic)
        subscription = self.io.create_subscription(cls, topic, callback, qos, raw=True)
        with self.lock:  # as the node opens a run: the topic is in its snapshot or added to its bag here
            self.topics[topic] = (type_name, offered)
            files = self.files
            if files is not None:
                files.recorder.add_topic(topic, type_name, offered_qos=offered)
        return subscription

    def _offered_qos(self, topic):
        profiles = []
        for info in self.node.get_publishers_info_by_topic(topic):
            q = info.qos_profile
            profiles.append(qos_profile(
                reliability="best_effort" if q.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
                durability="transient_local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
                history="keep_all" if q.history == HistoryPolicy.KEEP_ALL else "keep_last", depth=q.depth))
        return profiles or [qos_profile()]

    def discover(self):
        """During a run: subscribes to every topic it records as it appears (IMU streams, temperatures,
        joints...); between runs: drops those subscriptions again. On the io node's timer (its thread)."""
        with self.lock:
            recording = self.files is not None or self.armed
            if not recording:   # under the lock: a run opening now finds these topics gone from its snapshot
                dropped, self._extra = self._extra, {}
                for topic in dropped:
                    del self.topics[topic]
        if not recording:
            for subscription in dropped.values():
                self.io.destroy_subscription(subscription)
            return
        for topic, (type_name, handler, reliable, raw_handler) in self._during_runs.items():
            if topic not in self.topics:
                self._extra[topic] = self.subscribe(topic, type_name, handler, reliable, raw_handler)
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.topics or not types:
                continue
            if topic.startswith(self.prefixes) or topic in self.names:
                infos = self.node.get_publishers_info_by_topic(topic)
                reliable = all(i.qos_profile.reliability != ReliabilityPolicy.BEST_EFFORT for i in infos)
                try:
                    self._extra[topic] = self.subscribe(topic, types[0], reliable=reliable)
                except (ImportError, AttributeError, ValueError) as error:
                    self.node.get_logger().warning(f"cannot record {topic} ({types[0]}): {error}")

    def arm(self, armed):
        """A goal arrived (True: the run's subscriptions now, while it is prepared) or its run ended (False)."""
        self.armed = armed
        if armed and self.io.executor is not None:
            self.io.executor.create_task(self.discover)

    def open(self, files, snapshot):
        """The run's bag, recorded from now on (call under the lock); the topics subscribed since `snapshot`
        (the topics its bag was made with) are added to it, and those appearing from now on by discover()."""
        for topic, (type_name, offered) in self.topics.items():
            if topic not in snapshot:
                files.recorder.add_topic(topic, type_name, offered_qos=offered)
        self.files, self.written = files, set()
        if self.io.executor is not None:   # now, not at the discovery timer's next tick
            self.io.executor.create_task(self.discover)

    def wait_for_streams(self, closing, timeout=STREAM_START_S):
        """Until every sensor stream has a message in the open bag, or `timeout` s: step 1 then starts with
        each of them in the recording. One still without is named in the log and recorded as it comes."""
        deadline = time.monotonic() + timeout
        with self.lock:
            while self.streams_unwritten() and time.monotonic() < deadline and not closing():
                self.lock.wait(0.02)
            missing = self.streams_unwritten()
        if missing:
            self.node.get_logger().warning(f"nothing yet on {', '.join(missing)} {timeout:g} s after the run opened")

    def streams_unwritten(self):
        """The subscribed sensor streams (imu/...: the frame rate's topics) with no message in the open run's bag
        yet; call under the lock. The periodic topics (diagnostics, once a second) are not waited for."""
        return sorted(t for t in self.topics if t.startswith(self.prefixes) and t not in self.written)

    def flush(self):
        files = self.files
        if files is not None:
            files.recorder.flush_if_due()
