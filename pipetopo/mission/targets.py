"""Constants that ``pipetopo convert``'s options need before a reader or writer is imported.

``TARGETS``: the forms a mission can be written in; ``CHUNK_BYTES``: the MCAP writer's chunk size
before compression (rosbag2's default, 1 MiB).
"""

TARGETS = ("mcap", "rosbag2", "folder")
CHUNK_BYTES = 1024 * 1024
