"""rosbag2 bags of the node graph, ROS-free (``rosbags`` only): topic table, writing, inspection, reading.

The recorder node (:mod:`rlga_ros.nodes.recorder_node`) and the player (:mod:`rlga_ros.nodes.player`) are the rclpy
shells; ``rlga bag info`` and ``rlga learn-offline`` (:mod:`rlga_ros.offline`) need no ROS at all.
See docs/BAGS.md. Beside this module: :mod:`.tf` (TF written into a bag), :mod:`.view` (the TF check,
``rlga bag render``), :mod:`.command` (``rlga bag``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..core import contract
from ..core.contract import QosSpec
from ..core.errors import RlgaError

RANGE = "sensor_msgs/msg/Range"
SCAN = "sensor_msgs/msg/LaserScan"
ODOM = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"
JOINT = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"
DIAG = "diagnostic_msgs/msg/DiagnosticArray"
MARKERS = "visualization_msgs/msg/MarkerArray"
TF = "tf2_msgs/msg/TFMessage"


class BagError(RlgaError, ValueError):
    """A bag is missing, unreadable or not what was expected; the message names the bag and the problem."""


@dataclass(frozen=True)
class TopicSpec:
    name: str  # as the nodes name it (relative, except /clock)
    msgtype: str
    kind: str  # 'sensor' | 'command' | 'status' | 'latched' (transient local, depth 1) | 'tf'
    required: bool = True  # the recorder's "all topics" handshake waits for a publisher (not for optional ones)


def graph_topics(sonar_layout: str = "single_topic", sonar_topic: str = "sonar") -> list[TopicSpec]:
    """Every topic of docs/TOPICS.md, sonar per ``sonar_layout``."""
    sonar_type = SCAN if sonar_layout == "scan" else RANGE
    sonar = dict.fromkeys(contract.sonar_topics(sonar_layout, sonar_topic))
    return [TopicSpec(t, sonar_type, "sensor") for t in sonar] + [
        TopicSpec("bumper", RANGE, "sensor"),
        TopicSpec("odom", ODOM, "sensor"),
        TopicSpec("cmd_vel", TWIST, "command"),
        TopicSpec("initialpose", POSE, "command"),
        TopicSpec("state", JOINT, "command"),
        TopicSpec("/clock", CLOCK, "command"),
        TopicSpec("learner/status", DIAG, "status"),
        TopicSpec("/diagnostics", DIAG, "status", required=False),
        TopicSpec("markers", MARKERS, "sensor", required=False),
        TopicSpec("map_markers", MARKERS, "latched", required=False),
    ]


TF_TOPICS = (TopicSpec("/tf_static", TF, "latched", required=False), TopicSpec("/tf", TF, "tf", required=False))
"""Written by the recorder itself from the odometry and the sonar geometry (no tf2_msgs for rclpy here)."""


def offered_qos(spec: TopicSpec, mode: str, sensor_qos: str = "auto") -> QosSpec:
    """The QoS the project's publishers offer on ``spec`` (docs/TOPICS.md, QoS table; sensor and command
    topics: :mod:`rlga_ros.core.contract`)."""
    if spec.kind == "status":
        return QosSpec(True, 10)
    if spec.kind == "latched":
        return QosSpec(True, 1, transient_local=True)
    if spec.kind == "tf":
        return QosSpec(True, 100)  # tf2_ros' TransformBroadcaster
    if spec.kind == "command":
        return contract.command_qos(mode)
    return contract.sensor_qos(sensor_qos, mode)


def _rosbags_qos(q: QosSpec):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST,
        q.depth,
        QosReliability.RELIABLE if q.reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if q.transient_local else QosDurability.VOLATILE,
        zero,
        zero,
        QosLiveliness.AUTOMATIC,
        zero,
        False,
    )


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def open_writer(path, storage: str = "mcap", compress: bool = False):
    """An open rosbags ``Writer`` (version 9) for a new bag directory ``path``."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError

    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
    if plugin is None:
        raise BagError(f"{path}: unknown storage {storage!r} (mcap or sqlite3)")
    try:
        w = Writer(Path(path), version=9, storage_plugin=plugin)
        if compress:
            if storage != "mcap":
                raise BagError(f"{path}: compression is only offered for mcap (zstd chunks)")
            w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        w.open()
    except WriterError as e:
        raise BagError(f"{path}: cannot create the bag: {e}") from None
    return w


def add_connection(
    writer, topic: str, spec: TopicSpec, mode: str, sensor_qos: str = "auto", offered: QosSpec | None = None
):
    """A connection with the QoS the project's publishers offer on ``spec`` (or ``offered``: discovered)."""
    q = offered if offered is not None else offered_qos(spec, mode, sensor_qos)
    return writer.add_connection(
        topic, spec.msgtype, typestore=typestore(), serialization_format="cdr", offered_qos_profiles=[_rosbags_qos(q)]
    )


ROS_DISTRO = "jazzy"


def set_ros_distro(path, distro: str = ROS_DISTRO) -> None:
    """rosbags writes ``ros_distro: rosbags`` into metadata.yaml; a bag of this graph is a Jazzy bag.
    Rewritten atomically after the writer closed (the copy inside the mcap file keeps rosbags')."""
    md = Path(path) / "metadata.yaml"
    text = md.read_text()
    new = text.replace("ros_distro: rosbags", f"ros_distro: {distro}")
    if new != text:
        tmp = md.with_name(".metadata.yaml.tmp")
        tmp.write_text(new)
        tmp.replace(md)


# --------------------------------------------------------------------------------------------------
# Opening and inspecting


def _check_path(path) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag (expected a rosbag2 directory with metadata.yaml)")
    if p.is_dir() and not (p / "metadata.yaml").exists():
        if _storage_file(p) is not None:
            raise BagError(
                f"{p}: unfinished bag (metadata.yaml missing: the recorder was killed?); "
                f"`rlga bag repair {p}` rebuilds it from what was written"
            )
        raise BagError(f"{p}: not a rosbag2 bag (metadata.yaml missing)")
    if p.is_dir():  # checked with the core's caps (size, aliases, depth) before rosbags parses it
        from ..core.safe_load import load_yaml_file

        try:
            md = load_yaml_file(p / "metadata.yaml", what="bag metadata", expect=dict, error=BagError)
            if not isinstance(md.get("rosbag2_bagfile_information"), dict):
                raise BagError(f"{p / 'metadata.yaml'}: rosbag2_bagfile_information missing or not a mapping")
        except BagError as e:
            raise BagError(f"{p}: unreadable bag ({e})") from None
    return p


def open_reader(path):
    """An open ``rosbags.highlevel.AnyReader`` on one bag, or BagError naming the bag and the problem."""
    from rosbags.highlevel import AnyReader

    p = _check_path(path)
    try:
        r = AnyReader([p], default_typestore=typestore())
        r.open()
    except Exception as e:  # ReaderError, AnyReaderError, yaml/struct errors of a damaged file
        raise BagError(f"{p}: unreadable bag ({type(e).__name__}: {' '.join(str(e).split())[:300]})") from None
    return r


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else path.stat().st_size


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return str(n)


def bag_info(path) -> dict:
    """What ``rlga bag info`` prints, as a dict (topics with type, count, QoS; storage; duration)."""
    from rosbags.rosbag2 import Reader

    p = _check_path(path)
    try:
        with Reader(p) as r:
            topics = []
            for c in sorted(r.connections, key=lambda c: c.topic):
                q = c.ext.offered_qos_profiles
                topics.append(
                    {
                        "topic": c.topic,
                        "type": c.msgtype,
                        "count": c.msgcount,
                        "serialization_format": c.ext.serialization_format,
                        "qos": [
                            {
                                "reliability": x.reliability.name,
                                "history": x.history.name,
                                "depth": x.depth,
                                "durability": x.durability.name,
                            }
                            for x in q
                        ],
                    }
                )
            from ..core.safe_load import load_yaml_file

            md = load_yaml_file(p / "metadata.yaml", what="bag metadata", expect=dict, error=BagError).get(
                "rosbag2_bagfile_information", {}
            )
            if not isinstance(md, dict):
                raise BagError(f"{p / 'metadata.yaml'}: rosbag2_bagfile_information must be a mapping")
            n = r.message_count
            info = {
                "path": str(p),
                "files": [f.get("path", "?") for f in md.get("files", [])]
                or [str(x) for x in md.get("relative_file_paths", [])],
                "size": _size(p),
                "storage": md.get("storage_identifier", "?"),
                "version": md.get("version"),
                "duration_ns": r.duration if n else 0,
                "start_ns": r.start_time if n else 0,
                "end_ns": r.end_time if n else 0,
                "messages": n,
                "topics": topics,
                "custom_data": dict(md.get("custom_data") or {}),
                "ros_distro": md.get("ros_distro"),
            }
    except BagError:
        raise
    except Exception as e:
        raise BagError(f"{p}: unreadable bag ({type(e).__name__}: {e})") from None
    rec = info["custom_data"].get("rlga_ros.recorder")
    if rec:
        try:
            info["recorder_counts"] = json.loads(rec)
        except json.JSONDecodeError:
            pass
    return info


def _when(ns: int) -> str:
    """Seconds, and the UTC date when the time is a wall-clock one (sim-time bags start at 0)."""
    if ns > 10**18:  # after 2001: system time
        import datetime

        d = datetime.datetime.fromtimestamp(ns * 1e-9, datetime.timezone.utc)
        return f"{ns * 1e-9:.3f} s ({d.isoformat(timespec='milliseconds')})"
    return f"{ns * 1e-9:.3f} s"


def format_info(info: dict) -> str:
    """``ros2 bag info``-like text."""
    dur = info["duration_ns"] * 1e-9
    lines = [
        f"Files:             {', '.join(info['files'])}",
        f"Bag size:          {_human(info['size'])}",
        f"Storage id:        {info['storage']} (rosbag2 version {info['version']})",
        f"Duration:          {dur:.3f}s",
        f"Start:             {_when(info['start_ns'])}",
        f"End:               {_when(info['end_ns'])}",
        f"Messages:          {info['messages']}",
    ]
    cd = info.get("custom_data") or {}
    if info.get("ros_distro"):
        lines.insert(3, f"ROS distro:        {info['ros_distro']}")
    if cd.get("rlga_ros.recorded_at"):
        src = cd.get("rlga_ros.time_source", "?")
        lines.append(
            f"Recorded at:       {cd['rlga_ros.recorded_at']} (wall clock; message times: "
            f"{'sim time from 0' if src == 'sim' else 'system time'})"
        )
    counts = info.get("recorder_counts") or {}
    for i, t in enumerate(info["topics"]):
        q = t["qos"][0] if t["qos"] else None
        qos = f" | QoS: {q['reliability']}, {q['history']} {q['depth']}, {q['durability']}" if q else ""
        rec = counts.get(t["topic"])
        lost = f" | Lost: {rec['received'] - rec['written']}" if rec else ""
        head = "Topic information: " if i == 0 else "                   "
        lines.append(
            f"{head}Topic: {t['topic']} | Type: {t['type']} | Count: {t['count']} | "
            f"Serialization Format: {t['serialization_format']}{qos}{lost}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# Completeness of a recorded lock-step run


def recorded_keys(path) -> tuple[dict[str, set], dict[str, int]]:
    """(unique keys per topic, message count per topic) of a bag: ``(stamp, frame_id)`` for ``/sonar``,
    ``header.stamp`` for the other stamped topics, the time for ``/clock`` (ns). ``/initialpose`` and
    ``/learner/status`` are only counted. Compare with the cycles a run published (:func:`lost_in_run`)."""
    per: dict[str, set] = {}
    counts: dict[str, int] = {}
    r = open_reader(path)
    try:
        for c, _t, raw in r.messages():
            counts[c.topic] = counts.get(c.topic, 0) + 1
            m = r.deserialize(raw, c.msgtype)
            if c.topic == "/clock":
                per.setdefault(c.topic, set()).add(contract.stamp_ns(m.clock))
            elif hasattr(m, "header") and c.topic not in ("/initialpose", "/learner/status"):
                ns = contract.stamp_ns(m.header.stamp)
                per.setdefault(c.topic, set()).add((ns, m.header.frame_id) if c.topic == "/sonar" else ns)
    finally:
        r.close()
    return per, counts


def lost_in_run(path, cycles: int, steps: int) -> dict[str, dict[str, int]]:
    """Per topic ``{"published": n, "recorded": m}`` for a lock-step learning run of ``cycles`` cycles
    (stamps > 0; the start-up cycle 0 is published before the recorder's handshake) and ``steps``
    learning steps (one ``cmd_vel`` each; every other cycle is a teleport, one ``initialpose``)."""
    per, counts = recorded_keys(path)
    new = {t: {k for k in v if (k[0] if isinstance(k, tuple) else k) > 0} for t, v in per.items()}
    out = {"/sonar": {"published": 16 * cycles, "recorded": len(new.get("/sonar", ()))}}
    for t in ("/bumper", "/odom", "/state", "/clock"):
        out[t] = {"published": cycles, "recorded": len(new.get(t, ()))}
    out["/cmd_vel"] = {"published": steps, "recorded": counts.get("/cmd_vel", 0)}
    out["/initialpose"] = {"published": cycles - steps, "recorded": counts.get("/initialpose", 0)}
    return out


# --------------------------------------------------------------------------------------------------
# Crash tolerance: periodic flushes while recording, repair after a crash

MCAP_MAGIC = b"\x89MCAP0\r\n"


def flush(writer) -> bool:
    """Make what ``writer`` (an open rosbags ``Writer``) holds durable against a kill of this process:
    mcap: close the pending chunk (if it has messages) and flush the file; sqlite3: commit.

    Uses the storage objects of rosbags 0.11 (pinned in requirements/constraints.txt): rosbags itself
    only writes a chunk per MiB and commits once, at close. True if anything was written."""
    storage = getattr(writer, "storage", None)
    if storage is None:
        return False
    if hasattr(storage, "close_chunk"):  # McapWriter
        if not storage.chunk.msgs:
            return False
        storage.close_chunk()
        storage.bio.flush()
        return True
    conn = getattr(storage, "conn", None)  # Sqlite3Writer
    if conn is not None and conn.in_transaction:
        conn.commit()
        return True
    return False


def _storage_file(p: Path) -> Path | None:
    files = sorted(p.glob("*.mcap")) + sorted(p.glob("*.db3"))
    return files[0] if len(files) == 1 else None


def mcap_complete_prefix(path: Path) -> tuple[int, bool]:
    """(end of the last complete data record, file has a footer) of an mcap file written by rosbags,
    scanning the top-level records (opcode u8, length u64, body) from the start."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            raise BagError(f"{path}: not an mcap file (bad magic)")
        pos = 8
        while pos + 9 <= size:
            head = f.read(9)
            op, length = head[0], int.from_bytes(head[1:], "little")
            if op in (0x0F, 0x02):  # data end / footer: everything before it is complete
                return pos, op == 0x02 or size >= pos + 9 + length
            if pos + 9 + length > size:  # cut off by the kill
                break
            f.seek(length, 1)
            pos += 9 + length
        return pos, False


def needs_repair(path) -> bool:
    """True if the bag directory has a storage file but no metadata.yaml, or an mcap without footer."""
    p = Path(path)
    store = _storage_file(p) if p.is_dir() else None
    if store is None:
        return False
    if not (p / "metadata.yaml").exists():
        return True
    if store.suffix == ".mcap":
        with open(store, "rb") as f:
            f.seek(max(0, store.stat().st_size - 8))
            return f.read(8) != MCAP_MAGIC
    return False


def _salvage_mcap(store: Path, work: Path):
    """(connections, message iterator) of the complete part of a damaged mcap, via a copy of that part
    with a footer (rosbags' McapReader then scans it without an index)."""
    from rosbags.rosbag2.storage_mcap import McapReader

    end, _ = mcap_complete_prefix(store)
    copy = work / "salvage.mcap"
    with open(store, "rb") as src, open(copy, "wb") as dst:
        remaining = end
        while remaining:
            buf = src.read(min(remaining, 1 << 20))
            if not buf:
                break
            dst.write(buf)
            remaining -= len(buf)
        dst.write(b"\x02" + (20).to_bytes(8, "little") + bytes(20) + MCAP_MAGIC)
    r = McapReader(copy)
    r.open()
    conns = [
        (c.topic, c.msgtype, c.ext.serialization_format, list(c.ext.offered_qos_profiles), c.id, c.msgdef.data)
        for c in r.connections
    ]
    return conns, ((c.id, t, d) for c, t, d in r.messages(r.connections)), r.close, store.stat().st_size - end


def _salvage_sqlite(store: Path, work: Path):
    """(connections, message iterator) of the committed rows of a db3 (a copy, with its journal)."""
    import shutil
    import sqlite3

    from rosbags.rosbag2.metadata import parse_qos

    for f in store.parent.glob(store.name + "*"):  # .db3 and a -journal / -wal beside it
        shutil.copy2(f, work / f.name)
    conn = sqlite3.connect(work / store.name)
    try:
        rows = conn.execute(
            "SELECT id, name, type, serialization_format, offered_qos_profiles FROM topics ORDER BY id"
        ).fetchall()
    except sqlite3.DatabaseError as e:
        conn.close()
        raise BagError(f"{store}: unreadable sqlite3 storage ({e})") from None
    conns = [(name, typ, fmt, parse_qos(qos), cid, None) for cid, name, typ, fmt, qos in rows]
    msgs = conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id")
    return conns, ((cid, t, bytes(d)) for cid, t, d in msgs), conn.close, 0


def repair(path) -> dict:
    """Rebuild a bag that its recorder did not close (SIGKILL, power loss): what was written (mcap:
    every complete chunk; sqlite3: every committed row) becomes a new, complete bag at ``path``
    (index, summary, metadata.yaml, readable by ``rlga bag info`` and rosbags); the damaged original
    is kept beside it as ``<path>.damaged``. A bag that needs no repair is left alone."""
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer

    p = Path(path)
    if not p.is_dir():
        raise BagError(f"{p}: no such bag directory")
    store = _storage_file(p)
    if store is None:
        raise BagError(f"{p}: no single .mcap or .db3 storage file to repair")
    if not needs_repair(p):
        return {"path": str(p), "repaired": False, "reason": "complete (metadata.yaml and index present)"}
    damaged = p.with_name(p.name + ".damaged")
    if damaged.exists():
        raise BagError(f"{damaged}: exists already (an earlier repair); move it away first")
    work = p.with_name(f".{p.name}.repair-tmp")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        mcap = store.suffix == ".mcap"
        conns, msgs, close, dropped = (_salvage_mcap if mcap else _salvage_sqlite)(store, work)
        out = work / p.name
        w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
        w.open()
        ts = typestore()
        new = {}
        try:
            for topic, msgtype, fmt, qos, cid, msgdef in conns:
                try:
                    new[cid] = w.add_connection(
                        topic, msgtype, typestore=ts, serialization_format=fmt, offered_qos_profiles=qos
                    )
                except Exception:
                    if not msgdef:  # a type the Jazzy store does not know, and no definition kept
                        raise
                    new[cid] = w.add_connection(
                        topic,
                        msgtype,
                        msgdef=msgdef,
                        rihs01="RIHS01_" + "0" * 64,
                        serialization_format=fmt,
                        offered_qos_profiles=qos,
                    )
            n = 0
            first = last = None
            for cid, t, data in msgs:
                if cid in new:
                    w.write(new[cid], t, data)
                    n += 1
                    first = t if first is None else first
                    last = t
        finally:
            close()
        summary = {
            "source": store.name,
            "storage": "mcap" if mcap else "sqlite3",
            "messages": n,
            "unreadable_tail_bytes": dropped,
            "first_ns": first,
            "last_ns": last,
        }
        w.set_custom_data("rlga_ros.repair", json.dumps(summary, sort_keys=True))
        w.close()
        p.rename(damaged)
        out.rename(p)
        set_ros_distro(p)
    except BagError:
        raise
    except Exception as e:
        raise BagError(f"{p}: repair failed ({type(e).__name__}: {e}); the bag is unchanged") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {"path": str(p), "repaired": True, "damaged": str(damaged), **summary}
