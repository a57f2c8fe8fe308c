"""Which discovery lease a process announces: short for whoever sends table goals, longer for nodes that serve.

A participant's lease is how long its peers keep it in the graph after its last announcement. The table
stops a goal whose sender left the graph, so a sender's lease bounds that stop: the shipped profiles
announce 0.7 s (the 1 s unattended-motion stop, docs/contracts.md). Each peer checks every remote
participant's liveliness once a lease, and that check is one side of a Fast DDS 2.14 deadlock
(eProsima/Fast-DDS issue 6502, open: a receive thread removing a leaving peer's writer under the discovery
mutex waits for the event thread, which waits for that mutex in the check). The nodes that never send a
table goal (SERVING_NODES: the table, the sensor bridge, the simulator, the solver) therefore announce
SERVING_LEASE_S when autocal or the tests start them: their peers check them seven times less often, and
nothing waits on them leaving. Every other process (the sequencer and the console send table goals,
autocal's commands, a user's clients, a node started by hand) keeps the profile's own lease.
"""

import hashlib
import os
import pathlib
import tempfile
import xml.etree.ElementTree as ElementTree

__all__ = ["SERVING_NODES", "SERVING_LEASE_S", "SERVING_ANNOUNCEMENT_S", "ProfileError", "serving_profile",
           "environment_for"]

SERVING_LEASE_S = 5.0
SERVING_ANNOUNCEMENT_S = 0.5     # ten announcements a lease: a loaded machine delaying a few drops nobody
SERVING_NODES = frozenset({"rotary_table", "imu_bridge", "rig_sim", "calib_solver"})

_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


class ProfileError(ValueError):
    """A Fast DDS profile that cannot be read or has no participant profile."""


def _duration(element, seconds, ns):
    for child in list(element):
        element.remove(child)
    whole = int(seconds)
    ElementTree.SubElement(element, f"{ns}sec").text = str(whole)
    ElementTree.SubElement(element, f"{ns}nanosec").text = str(round((seconds - whole) * 1e9))


def _child(parent, name, ns):
    found = parent.find(f"{ns}{name}")
    return found if found is not None else ElementTree.SubElement(parent, f"{ns}{name}")


def serving_profile(profile, lease=SERVING_LEASE_S, announcement=SERVING_ANNOUNCEMENT_S):
    """The path of a copy of the Fast DDS profile `profile` whose participant profiles announce `lease` s every
    `announcement` s; everything else (transports, locators, peers) as in `profile`. Written once per content
    into a directory of this user's under the temporary directory."""
    path = pathlib.Path(profile)
    try:
        text = path.read_bytes()
        root = ElementTree.fromstring(text)
    except (OSError, ElementTree.ParseError) as exc:
        raise ProfileError(f"{path}: cannot read the Fast DDS profile: {exc}") from None
    ns = root.tag[:root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    participants = list(root.iter(f"{ns}participant"))
    if not participants:
        raise ProfileError(f"{path}: no <participant> profile to set the lease of")
    for participant in participants:
        discovery = _child(_child(_child(participant, "rtps", ns), "builtin", ns), "discovery_config", ns)
        _duration(_child(discovery, "leaseDuration", ns), lease, ns)
        _duration(_child(discovery, "leaseAnnouncement", ns), announcement, ns)
    if ns:
        ElementTree.register_namespace("", ns[1:-1])
    out = ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)
    digest = hashlib.sha256(text + f"{lease}/{announcement}".encode()).hexdigest()[:16]
    directory = pathlib.Path(tempfile.gettempdir(), f"autocal-dds-{os.getuid()}")
    directory.mkdir(mode=0o700, exist_ok=True)
    target = directory / f"{path.stem}-serving-{digest}.xml"
    if not target.exists() or target.read_bytes() != out:
        partial = directory / f".{target.name}.{os.getpid()}"
        partial.write_bytes(out)
        os.replace(partial, target)
    return target


def environment_for(package, env):
    """The environment `env` of a node of `package`: a serving node gets the serving copy of the profile env
    names (none named: Fast DDS's own default lease, 20 s, is left); any other gets env unchanged."""
    profile = env.get(_PROFILE_VARIABLES[0]) or env.get(_PROFILE_VARIABLES[1])
    if package not in SERVING_NODES or not profile:
        return env
    serving = str(serving_profile(profile))
    return dict(env, **{name: serving for name in _PROFILE_VARIABLES})
