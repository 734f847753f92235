"""`Topic` s into an MCAP file that ROS 2 and Foxglove read: `write_mcap`.

Pure of Drake.  The file has the ``ros2`` profile: one schema per message
type (encoding ``ros2msg``, `cmd_drake.rosbridge.cdr.schema_text`), one
channel per topic (message encoding ``cdr``; the latched topics with
``offered_qos_profiles`` of durability *transient local* in the channel's
metadata, as ``ros2 bag record`` writes them, so that ``ros2 bag play``
re-publishes them latched), the messages in time order, zstd-compressed
chunks, and the metadata records given (e.g. the scenario).  ROS 2 reads
the file as a bag of the ``mcap`` storage plugin: ``ros2 bag info run.mcap``,
``ros2 bag play run.mcap`` (Iron and later; Humble with
``ros-humble-rosbag2-storage-mcap`` and ``-s mcap``); `bag_metadata` is the
rosbag2 ``metadata.yaml`` (format version 8) that makes the file's folder a
bag, ``ros2 bag play DIR``.
"""

from __future__ import annotations

import heapq

__all__ = ["LATCHED_QOS", "bag_metadata", "in_time_order", "write_mcap"]

#: rosbag2's YAML of one transient-local (latched), reliable publisher.
LATCHED_QOS = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n"
               "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
               "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n"
               "  liveliness: 1\n  liveliness_lease_duration:\n"
               "    sec: 2147483647\n    nsec: 4294967295\n"
               "  avoid_ros_namespace_conventions: false\n")


def write_mcap(stream, topics, metadata: dict | None = None) -> dict:
    """Write ``topics`` (`cmd_drake.rosbridge.topics.Topic`) and the ``metadata``
    records (name -> {key: text}) to the binary ``stream``.  Returns the
    number of messages per topic."""
    from mcap.writer import CompressionType, Writer

    from cmd_drake import __version__
    from cmd_drake.rosbridge.cdr import schema_text
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library=f"cmd_drake {__version__}")
    schemas, channels = {}, []
    for topic in topics:
        if topic.type not in schemas:
            schemas[topic.type] = writer.register_schema(
                topic.type, "ros2msg", schema_text(topic.type).encode())
        meta = {"offered_qos_profiles": LATCHED_QOS} if topic.latched else {}
        channels.append(writer.register_channel(topic.name, "cdr", schemas[topic.type], meta))
    # every topic's messages are in time order: merge them
    sequence = [0] * len(topics)
    for t, k, j in in_time_order(topics):
        writer.add_message(channels[k], log_time=t, data=topics[k].messages[j],
                           publish_time=t, sequence=sequence[k])
        sequence[k] += 1
    for name, record in (metadata or {}).items():
        writer.add_metadata(name, {str(k): str(v) for k, v in record.items()})
    writer.finish()
    return {topic.name: len(topic.messages) for topic in topics}


def in_time_order(topics):
    """``(time, k, j)`` for message j of topic k of ``topics``, every topic's messages
    merged in time order (each topic's are in order already)."""
    return heapq.merge(*(_keyed(topic.times, k) for k, topic in enumerate(topics)))


def _keyed(times, k: int):
    """``(time, k, j)`` for message j of topic k, in order."""
    return ((int(t), k, j) for j, t in enumerate(times))


def bag_metadata(topics, filename: str = "run.mcap") -> str:
    """rosbag2's ``metadata.yaml`` (version 8, storage ``mcap``) of the MCAP file
    ``filename`` holding ``topics``: its folder is then a ROS 2 bag."""
    import yaml

    from cmd_drake.rosbridge.cdr import TYPESTORE
    times = [int(t) for topic in topics for t in topic.times[:1]] + \
        [int(topic.times[-1]) for topic in topics if len(topic.times)]
    start = min(times) if times else 0
    duration = (max(times) - start) if times else 0
    count = sum(len(topic.messages) for topic in topics)
    info = {
        "version": 8, "storage_identifier": "mcap", "relative_file_paths": [filename],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start}, "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic.name, "type": topic.type,
                                "serialization_format": "cdr",
                                "offered_qos_profiles": LATCHED_QOS if topic.latched else "",
                                "type_description_hash": TYPESTORE.hash_rihs01(topic.type)},
             "message_count": len(topic.messages)} for topic in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": filename, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None, "ros_distro": "",
    }
    return yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
