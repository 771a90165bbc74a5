"""``run.mcap``: a run's recording as ROS 2 messages for Foxglove, ``ros2 bag play`` and rosbags.

- :mod:`~anticipate.app.mcap_recording.schemas`: the ``ros2msg`` schema text of a message type;
- :mod:`~anticipate.app.mcap_recording.topics`: the topics, their types, rates and QoS;
- :mod:`~anticipate.app.mcap_recording.convert` and ``markers``: the run's data as message dicts;
- :mod:`~anticipate.app.mcap_recording.sources`: where the data comes from (the simulated lab,
  the ROS 2 backend);
- :mod:`~anticipate.app.mcap_recording.writer`: :class:`~anticipate.app.mcap_recording.writer.McapRecorder`,
  the recording of a mission runner's ticks;
- :mod:`~anticipate.app.mcap_recording.mcap_file`: the file and the process that writes it,
  :func:`~anticipate.app.mcap_recording.mcap_file.read_provenance`.

The modules are imported one by one (``from anticipate.app.mcap_recording.writer import
McapRecorder``): the writing process needs only the file's.
"""

__all__: list[str] = []
