"""The rigs of a ROS graph: the namespaces holding a rig's nodes or topics, and their names on the page and in the API.

A rig is a ROS namespace (`--rig NAME`: /NAME; the default rig: the root namespace, "/"). The console
counts a namespace as a rig when a rotary_table or imu_bridge node lives there, or something publishes
its table/state or imu/raw_frame there (a rig whose nodes carry other names).
"""

RIG_NODES = ("rotary_table", "imu_bridge")
RIG_TOPICS = ("table/state", "imu/raw_frame")


def name_of(namespace):
    """A rig's name from its namespace: "/rig_a" -> "rig_a"; the root namespace -> "" (the default rig)."""
    return namespace.strip("/")


def namespace_of(name):
    """A rig's namespace from its name ("" or "/": the root)."""
    return "/" + name.strip("/")


def topic(namespace, relative):
    """The absolute name of a rig's topic, service or action: ("/rig_a", "table/stop") -> "/rig_a/table/stop"."""
    return f"{namespace.rstrip('/')}/{relative}"


def discover(nodes, published_topics):
    """{namespace: sorted rig node names} of the rigs in a graph.

    nodes: (name, namespace) of every node; published_topics: absolute names of topics that have a
    publisher. A namespace found by a topic alone has no rig node names.
    """
    found = {}
    for name, namespace in nodes:
        if name in RIG_NODES:
            found.setdefault(namespace, set()).add(name)
    for name in published_topics:
        for relative in RIG_TOPICS:
            if name.endswith("/" + relative):
                found.setdefault(name[:-len(relative) - 1] or "/", set())
    return {namespace: sorted(names) for namespace, names in found.items()}


def rig_topic_candidates(topic_names):
    """The topics worth asking for publishers: a rig's table/state or imu/raw_frame in any namespace."""
    return [t for t in topic_names if any(t.endswith("/" + r) for r in RIG_TOPICS)]


def listing(found, shown):
    """The API's list of rigs, by name: every rig found, and the shown one even while it is not (yet) seen."""
    rigs = dict(found)
    rigs.setdefault(shown, [])
    return [{"name": name_of(ns), "namespace": ns, "nodes": list(rigs[ns]), "seen": ns in found,
             "shown": ns == shown} for ns in sorted(rigs)]


def resolve(value, found, shown):
    """The namespace of the rig a request names (a body's `rig`), or ValueError naming the rigs there are.

    None (no `rig` in the body) is the shown rig; a name must be that of a rig found in the graph or
    the shown one.
    """
    if value is None:
        return shown
    if not isinstance(value, str):
        raise ValueError(f"rig: {value!r} is not a rig's name (a string)")
    namespace = namespace_of(value)
    if namespace != shown and namespace not in found:
        names = ", ".join(repr(name_of(ns)) for ns in sorted(set(found) | {shown}))
        raise ValueError(f"rig {value!r}: no such rig in the graph (rigs: {names})")
    return namespace
