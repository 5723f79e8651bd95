"""
rosbag2-compatible MCAP files: message definitions, a raw CDR writer, a topic reader.

Pure (no rclpy): the writer takes the serialized CDR bytes a ``raw=True``
subscription delivers, so recording needs no decoding. The file follows the
MCAP ``ros2`` profile that rosbag2's MCAP storage writes (and ``ros2 bag
info`` / ``ros2 bag play`` and Foxglove read): profile ``ros2``, schema
encoding ``ros2msg`` holding the message's ``.msg`` text followed by each
dependency's (a line of 80 ``=``, then ``MSG: <package>/<Type>``), message
encoding ``cdr``, the offered QoS as channel metadata, log time = receive
time, publish time = the publisher's source time (ns since the epoch).

The ``.msg`` files come from the installed interface packages' share
directories (``share/<package>/msg/``): the ament index when it is set up,
else the Python prefix (where the PyPI wheels install them).
"""

from dataclasses import dataclass
import os
from pathlib import Path
import re
import sys
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
DEFINITION_SEPARATOR = '=' * 80
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
# A field line: a type (optionally package/-qualified, bounded or an array), then a name.
_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+\w')
# rmw's "infinite" duration as rosbag2 (Jazzy) writes it in offered_qos_profiles
_INFINITE = '\n    sec: 9223372036\n    nsec: 854775807'


def split_type_name(type_name: str) -> Tuple[str, str]:
    """Return (package, Type) of 'pkg/msg/Type' or 'pkg/Type'."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Type)')


def share_roots() -> List[Path]:
    """Return the directories that may hold ``<package>/msg/*.msg``, most specific first."""
    roots = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / 'share')
    for prefix in (sys.prefix, sys.base_prefix, sys.exec_prefix):
        roots.append(Path(prefix) / 'share')
    unique = []
    for root in roots:
        if root not in unique:
            unique.append(root)
    return unique


def find_msg_file(package: str, name: str, roots: Optional[Sequence[Path]] = None) -> Path:
    """Return the ``.msg`` file of ``package/Name``; FileNotFoundError naming where it looked."""
    searched = []
    if roots is None:
        try:
            from ament_index_python.packages import get_package_share_directory
            candidate = Path(get_package_share_directory(package)) / 'msg' / f'{name}.msg'
            if candidate.is_file():
                return candidate
            searched.append(candidate)
        except (ImportError, LookupError, ValueError, OSError):
            pass    # no ament index here: look in the prefixes
        roots = share_roots()
    for root in roots:
        candidate = Path(root) / package / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
        searched.append(candidate)
    raise FileNotFoundError(f'no definition of {package}/msg/{name}: looked in '
                            + ', '.join(str(p) for p in searched))


def field_types(text: str, package: str) -> List[str]:
    """Return the non-primitive field types of a ``.msg`` text as 'pkg/Type', in order."""
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        match = _FIELD.match(line)
        if not match or match.group(1) in PRIMITIVE_TYPES:
            continue        # not a field, or a primitive one (constants are all primitive)
        kind = match.group(1)
        if kind == 'Header':
            kind = 'std_msgs/Header'
        elif '/' not in kind:
            kind = f'{package}/{kind}'
        if kind not in found:
            found.append(kind)
    return found


def message_definition(type_name: str, roots: Optional[Sequence[Path]] = None) -> str:
    """
    Return the full ``ros2msg`` definition of a message type, dependencies included.

    The type's ``.msg`` text, then each type it uses (depth first, once each),
    introduced by a line of 80 ``=`` and ``MSG: <package>/<Type>``.
    """
    package, name = split_type_name(type_name)
    texts: Dict[str, str] = {}
    order: List[str] = []

    def visit(full: str) -> None:
        pkg, typ = full.split('/')
        text = find_msg_file(pkg, typ, roots).read_text()
        texts[full] = text
        order.append(full)
        for dependency in field_types(text, pkg):
            if dependency not in texts:
                visit(dependency)

    visit(f'{package}/{name}')
    parts = [texts[order[0]].rstrip('\n')]
    for full in order[1:]:
        parts.append(f'{DEFINITION_SEPARATOR}\nMSG: {full}\n{texts[full].rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


@dataclass(frozen=True)
class TopicQos:
    """The QoS a topic is offered with (what rosbag2 stores per channel)."""

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False

    def offered_qos_profiles(self) -> str:
        """Return the rosbag2 (Jazzy) YAML of this profile as the only publisher's."""
        return (f'- history: keep_last\n  depth: {self.depth}\n'
                f"  reliability: {'reliable' if self.reliable else 'best_effort'}\n"
                f"  durability: {'transient_local' if self.transient_local else 'volatile'}\n"
                f'  deadline:{_INFINITE}\n  lifespan:{_INFINITE}\n'
                f'  liveliness: automatic\n  liveliness_lease_duration:{_INFINITE}\n'
                f'  avoid_ros_namespace_conventions: false')


class BagWriter:
    """Write serialized ROS 2 messages to an MCAP file in the rosbag2 layout."""

    def __init__(self, path, roots: Optional[Sequence[Path]] = None):
        """Open ``path`` for writing (zstd chunks, CRCs)."""
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library='zmp_lqr_ros rosbag_mcap')
        self._roots = roots
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self.counts: Dict[str, int] = {}
        self._closed = False

    def add_topic(self, topic: str, type_name: str, qos: TopicQos = TopicQos()) -> int:
        """Register a topic with its type ('pkg/msg/Type'); return its channel id."""
        if topic in self._channels:
            raise ValueError(f'topic {topic} registered twice')
        package, name = split_type_name(type_name)
        full = f'{package}/msg/{name}'
        if full not in self._schemas:
            text = message_definition(full, self._roots)
            self._schemas[full] = self._writer.register_schema(
                full, SCHEMA_ENCODING, text.encode())
        channel = self._writer.register_channel(
            topic, MESSAGE_ENCODING, self._schemas[full],
            {'offered_qos_profiles': qos.offered_qos_profiles()})
        self._channels[topic] = channel
        self.counts[topic] = 0
        return channel

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Append one message (CDR bytes) received at ``log_time_ns``."""
        if self._closed:
            return
        sequence = self.counts[topic]
        self._writer.add_message(self._channels[topic], int(log_time_ns), bytes(data),
                                 int(publish_time_ns if publish_time_ns else log_time_ns),
                                 sequence)
        self.counts[topic] = sequence + 1

    def add_metadata(self, name: str, values: Dict[str, str]) -> None:
        """Store a metadata record (string keys and values)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()


def iter_decoded(path, topics: Optional[Sequence[str]] = None) -> Iterator[tuple]:
    """Yield (topic, schema name, log_time_ns, decoded message) in log-time order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=topics, log_time_order=True):
            yield channel.topic, schema.name, message.log_time, decoded


def read_metadata(path) -> Dict[str, Dict[str, str]]:
    """Return the file's metadata records: name -> {key: value}."""
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        return {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}


def topic_types(path) -> Dict[str, str]:
    """Return topic -> schema (message type) name from the file's summary."""
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        return {}
    return {ch.topic: summary.schemas[ch.schema_id].name
            for ch in summary.channels.values()}
