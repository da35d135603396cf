"""rosbag2-compatible MCAP bags without rosbag2: write, read (damage-tolerant), reindex.

- :mod:`.writer` -- :class:`~.writer.BagWriter`: serialized messages -> ``<bag>/<bag>_0.mcap``
  (profile ``ros2``, ``ros2msg`` schemas, ``cdr`` messages, QoS and type hash per channel,
  chunks of <= 1 s so a crash loses at most the open chunk) + ``metadata.yaml``;
- :mod:`.metadata` -- ``metadata.yaml``, rosbag2_bagfile_information version 9;
- :mod:`.reader` -- :class:`~.reader.BagReader`: topics, counts, raw and decoded messages
  (``mcap`` / ``mcap_ros2``), problems reported with file and byte offset;
- :mod:`.reindex` -- rebuild ``metadata.yaml`` (and repair damaged files) from the data;
- :mod:`.definitions`, :mod:`.qos` -- message definitions / type hashes and QoS profiles as
  rosbag2 stores them; :mod:`.drops` -- lost-message counting from JointState stamps;
- :mod:`.rerun` -- re-run an adaptive law on a recorded JointState stream;
- :mod:`.cli` -- ``adaptive-control bag {info,reindex}``.

The ROS nodes on top are :mod:`adaptive_control.nodes.recorder` and
:mod:`adaptive_control.nodes.replay`.
"""
