"""Records a run to MCAP in the rosbag2 layout without ROS, so that a killed run stays readable and recoverable."""

import datetime
import functools
import json
import os
import pathlib
import re
import threading
import time

import yaml
from mcap.writer import CompressionType, Writer

BAG_FILE = "bag_0.mcap"
ROSBAG2_VERSION = 9  # the metadata.yaml version rosbag2 of Jazzy writes
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
              "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80


class RecorderError(RuntimeError):
    """A bag that cannot be written or recovered; names the file and the reason."""


# --- ros2msg schemas from the installed .msg files ------------------------------------------------------

def _prefixes():
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


# libyaml's emitter where PyYAML has it (the same text as the pure-Python one, a quarter of its time: a run's
# opening dumps every topic's QoS and every node's parameters on the way to its first step).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def safe_dump(data, **options):
    return yaml.dump(data, Dumper=_DUMPER, **options)


def find_msg_file(type_name, prefixes=None):
    """The installed definition share/<pkg>/msg/<Type>.msg of pkg/msg/Type (or pkg/Type)."""
    package, _, name = _split(type_name)
    for prefix in prefixes if prefixes is not None else _prefixes():
        path = pathlib.Path(prefix, "share", package, "msg", f"{name}.msg")
        if path.is_file():
            return path
    raise RecorderError(f"no definition of {type_name}: share/{package}/msg/{name}.msg is under no prefix "
                        f"of AMENT_PREFIX_PATH")


def _split(type_name):
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], "msg", parts[2]
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    raise RecorderError(f"{type_name!r} is not a message type name (pkg/msg/Type)")


def _dependencies(package, text):
    """The non-primitive field types of a .msg text, as pkg/msg/Type, in order of first use."""
    found = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2:
            continue
        field_type = re.sub(r"\[.*\]$", "", tokens[0])
        field_type = re.sub(r"<=\d+$", "", field_type)
        if "=" in tokens[1] or (len(tokens) > 2 and tokens[2].startswith("=")):
            continue  # a constant: always primitive
        if field_type in PRIMITIVES:
            continue
        if field_type == "Header":
            full = "std_msgs/msg/Header"
        elif "/" in field_type:
            pkg, _, name = _split(field_type)
            full = f"{pkg}/msg/{name}"
        else:
            full = f"{package}/msg/{field_type}"
        if full not in found:
            found.append(full)
    return found


def message_definition(type_name, prefixes=None):
    """The ros2msg schema of a type: its .msg text, then every dependency's behind a MSG: header."""
    package, _, name = _split(type_name)
    root = f"{package}/msg/{name}"
    texts = {}
    order = []
    pending = [root]
    while pending:
        current = pending.pop(0)
        if current in texts:
            continue
        text = find_msg_file(current, prefixes).read_text()
        texts[current] = text
        order.append(current)
        pending.extend(_dependencies(current.split("/")[0], text))
    parts = [texts[root].rstrip("\n")]
    for dependency in order[1:]:
        parts.append(f"{SEPARATOR}\nMSG: {dependency}\n{texts[dependency].rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


# An installed type's definition and hash, per install (AMENT_PREFIX_PATH): read once a process.
@functools.lru_cache(maxsize=256)
def _installed_definition(type_name, ament_prefix_path):
    return message_definition(type_name)


@functools.lru_cache(maxsize=256)
def _installed_hash(type_name, ament_prefix_path):
    return type_hash(type_name)


def type_hash(type_name, prefixes=None):
    """The type's RIHS01 hash from its installed .json type description ('' when there is none)."""
    try:
        path = find_msg_file(type_name, prefixes).with_suffix(".json")
        package, _, name = _split(type_name)
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            if entry.get("type_name") == f"{package}/msg/{name}":
                return entry.get("hash_string", "")
    except (OSError, ValueError, RecorderError):
        pass
    return ""


# --- QoS as rosbag2 writes it ---------------------------------------------------------------------------

def qos_profile(reliability="reliable", durability="volatile", history="keep_last", depth=10):
    """One offered QoS profile in the form rosbag2 (metadata version 9) writes."""
    infinite = {"sec": 9223372036, "nsec": 854775807}
    return {"history": history, "depth": depth, "reliability": reliability, "durability": durability,
            "deadline": dict(infinite), "lifespan": dict(infinite), "liveliness": "automatic",
            "liveliness_lease_duration": dict(infinite), "avoid_ros_namespace_conventions": False}


# --- the recorder ---------------------------------------------------------------------------------------

class Recorder:
    """Writes one rosbag2 directory (metadata.yaml + bag_0.mcap), chunked, a chunk out at least every flush_period s.

    Data reaches the kernel (not only this process' buffers) at every flush, so a SIGKILL loses at most the last
    flush_period of messages; `recover` then rebuilds the summary and metadata.yaml.
    """

    def __init__(self, bag_dir, chunk_size=64 * 1024, flush_period=0.25, clock=time.monotonic):
        self.bag_dir = pathlib.Path(bag_dir)
        self.bag_dir.mkdir(parents=True, exist_ok=False)
        self.path = self.bag_dir / BAG_FILE
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library="autocal calib_sequencer recorder")
        self._lock = threading.Lock()
        self._clock = clock
        self._flush_period = flush_period
        self._last_flush = clock()
        self._schemas = {}           # type name -> schema id
        self._topics = {}            # topic -> {"id", "type", "qos", "count"}
        self._start = None
        self._end = None
        self.closed = False
        self._flush_locked()
        write_metadata_yaml(self.bag_dir, self.topics_info(), 0, 0)

    def add_topic(self, topic, type_name, definition=None, offered_qos=None):
        """Registers a topic of a type (pkg/msg/Type); definition: the ros2msg text, found when omitted."""
        with self._lock:
            if topic in self._topics:
                return
            install = os.environ.get("AMENT_PREFIX_PATH", "")
            if type_name not in self._schemas:
                text = definition if definition is not None else _installed_definition(type_name, install)
                self._schemas[type_name] = self._writer.register_schema(type_name, "ros2msg", text.encode())
            qos = offered_qos if offered_qos is not None else [qos_profile()]
            qos_text = safe_dump(qos, sort_keys=False)
            digest = _installed_hash(type_name, install)
            channel = self._writer.register_channel(topic, "cdr", self._schemas[type_name],
                                                    {"offered_qos_profiles": qos_text, "topic_type_hash": digest})
            self._topics[topic] = {"id": channel, "type": type_name, "qos": qos_text, "count": 0, "hash": digest}

    def has_topic(self, topic):
        return topic in self._topics

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Writes one CDR-serialised message as it came from the middleware."""
        with self._lock:
            if self.closed:
                return
            entry = self._topics[topic]
            self._writer.add_message(entry["id"], log_time_ns, bytes(data),
                                     publish_time_ns if publish_time_ns is not None else log_time_ns,
                                     sequence=entry["count"])
            entry["count"] += 1
            self._start = log_time_ns if self._start is None else min(self._start, log_time_ns)
            self._end = log_time_ns if self._end is None else max(self._end, log_time_ns)
            if self._clock() - self._last_flush >= self._flush_period:
                self._flush_locked()

    def add_metadata(self, name, data):
        """An MCAP metadata record (string -> string), e.g. procedure, parameters, layout."""
        with self._lock:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            self._flush_locked()

    def flush_if_due(self):
        """Called on a timer: pushes out a partly filled chunk so nothing waits in memory past flush_period."""
        with self._lock:
            if not self.closed and self._clock() - self._last_flush >= self._flush_period:
                self._flush_locked()

    def _flush_locked(self):
        # The writer keeps the open chunk in memory; finishing it early is what bounds the loss on a kill.
        self._writer._Writer__finalize_chunk()  # noqa: SLF001 (mcap has no public "end this chunk now")
        self._file.flush()
        self._last_flush = self._clock()

    def topics_info(self):
        return [{"name": t, "type": e["type"], "qos": e["qos"], "count": e["count"], "hash": e["hash"]}
                for t, e in self._topics.items()]

    @property
    def message_count(self):
        return sum(e["count"] for e in self._topics.values())

    def close(self):
        """Writes the summary (index, statistics) and metadata.yaml."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            write_metadata_yaml(self.bag_dir, self.topics_info(), self._start or 0, self._end or 0)


class RunDirectory:
    """A run's directory <time>-<unit>/: procedure.yaml, the bag/ being recorded, then observations.csv."""

    def __init__(self, directory, recorder, unit):
        self.directory = directory
        self.recorder = recorder
        self.unit = unit

    @classmethod
    def open(cls, root, unit_name, procedure, plan, parameters, layout, topics):
        """Makes the directory and starts its bag with the run's metadata.

        topics: topic -> (type name, offered QoS profiles) of everything recorded from the start.
        """
        root = pathlib.Path(root)
        unit = re.sub(r"[^A-Za-z0-9_.-]+", "_", unit_name or "unit")
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        directory = root / f"{stamp}-{unit}"
        suffix = 1
        while directory.exists():
            suffix += 1
            directory = root / f"{stamp}-{unit}-{suffix}"
        directory.mkdir(parents=True)
        (directory / "procedure.yaml").write_text(procedure.text)
        recorder = Recorder(directory / "bag")
        for topic, (type_name, qos) in topics.items():
            recorder.add_topic(topic, type_name, offered_qos=qos)
        recorder.add_metadata("procedure", {"name": procedure.name, "sha256": procedure.sha256,
                                            "text": procedure.text, "source": procedure.source})
        recorder.add_metadata("parameters", {node: safe_dump(values, sort_keys=True)
                                             for node, values in parameters.items()})
        recorder.add_metadata("layout", {"path": layout.path, "text": layout.text})
        recorder.add_metadata("plan", {"total_time_s": f"{plan.total_time:.3f}",
                                       "physical_minimum_s": f"{plan.physical_minimum:.3f}",
                                       "max_wrap_deg": f"{plan.max_wrap:.3f}"})
        return cls(directory, recorder, unit)

    def close(self, observations):
        """Closes the bag and writes the observation file; returns the CSV path (None without observations)."""
        self.recorder.close()
        return self.write_observations(observations)

    def write_observations(self, observations):
        """observations.csv (atomically, so a solve reading an earlier copy is not disturbed); None without any."""
        if not observations:
            return None
        from calib_solver import observations as obs_module

        return obs_module.write(self.directory / "observations.csv", observations)


def write_metadata_yaml(bag_dir, topics, start_ns, end_ns):
    """metadata.yaml as rosbag2 (version 9) writes it for an MCAP bag, written atomically."""
    count = sum(t["count"] for t in topics)
    duration = max(0, end_ns - start_ns)
    info = {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"], "serialization_format": "cdr",
                                "offered_qos_profiles": yaml.safe_load(t["qos"]) or [],
                                "type_description_hash": t.get("hash", "")},
             "message_count": t["count"]} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [BAG_FILE],
        "files": [{"path": BAG_FILE, "starting_time": {"nanoseconds_since_epoch": start_ns},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None,
        "ros_distro": "jazzy",
    }
    path = pathlib.Path(bag_dir) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    os.replace(tmp, path)


def recover(bag_dir, out_dir=None, with_salvage=False):
    """Rebuilds a bag cut short (SIGKILL, power loss) or damaged: every intact message, index and metadata.yaml redone.

    It reads through autocal_core.recording (which resynchronises after damage). Without out_dir the bag is
    rewritten in place and the damaged file kept beside it as bag_0.mcap.damaged; with out_dir a new bag
    directory is written there, with a `salvage` metadata record saying what the source lost, and the
    damaged one is left as it is. Returns the number of messages
    written, with the Salvage (what was kept and lost) when with_salvage; raises RecorderError for a file
    that holds no recording (empty, not MCAP).
    """
    import itertools

    from autocal_core.recording import Reader, RecordingError, find_bag

    bag_dir = pathlib.Path(bag_dir)
    try:
        source = find_bag(bag_dir)
        reader = Reader(source)
        records = reader.records()
        first = next(records, None)   # the file's checks (empty, not MCAP) happen here
    except RecordingError as exc:
        raise RecorderError(str(exc)) from None
    in_place = out_dir is None
    target_dir = source.parent if in_place else pathlib.Path(out_dir)
    target_dir.mkdir(parents=True, exist_ok=True)
    target = target_dir / (BAG_FILE + ".tmp")
    channel_ids, schema_ids, counts, names = {}, {}, {}, {}
    start = end = None
    with open(target, "wb") as out:
        writer = Writer(out, compression=CompressionType.NONE)
        writer.start(profile="ros2", library="autocal calib_sequencer recover")
        for record in itertools.chain([first] if first is not None else [], records):
            kind = type(record).__name__
            if kind == "Metadata":
                writer.add_metadata(record.name, record.metadata)
            elif kind == "Message":
                channel = reader.channels[record.channel_id]
                if record.channel_id not in channel_ids:
                    schema = reader.schemas.get(channel.schema_id)
                    if schema is None:
                        continue
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                    channel_ids[record.channel_id] = writer.register_channel(
                        channel.topic, channel.message_encoding, schema_ids[schema.id], channel.metadata)
                    counts[record.channel_id] = 0
                    names[record.channel_id] = (channel, schema)
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                counts[record.channel_id] += 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = record.log_time if end is None else max(end, record.log_time)
        salvage = reader.salvage
        if salvage.damaged and not in_place:   # a recovered copy says what its source lost (offline tools check it)
            writer.add_metadata("salvage", {"source": str(source), "description": salvage.describe(),
                                            "messages_lost": str(salvage.messages_lost),
                                            "exact": str(salvage.exact).lower()})
        writer.finish()
        out.flush()
        os.fsync(out.fileno())
    if in_place:
        os.replace(source, source.with_name(BAG_FILE + ".damaged"))
    os.replace(target, target_dir / BAG_FILE)
    topics = [{"name": ch.topic, "type": schema.name, "qos": ch.metadata.get("offered_qos_profiles", ""),
               "count": counts[cid], "hash": ch.metadata.get("topic_type_hash", "")}
              for cid, (ch, schema) in names.items()]
    write_metadata_yaml(target_dir, topics, start or 0, end or 0)
    count = sum(counts.values())
    return (count, reader.salvage) if with_salvage else count
