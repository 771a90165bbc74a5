"""Settings every test process and its subprocesses share.

Fast DDS's shared-memory transport was seen to leave a matched subscription without a single
message in a suite that starts and kills many participants on one machine (the stale segments of
killed processes are a known Fast DDS issue); the ROS 2 tests therefore use the UDP transport on
loopback, which is what separate machines use anyway. ``FASTDDS_BUILTIN_TRANSPORTS`` set in the
environment wins (``SHM`` or ``DEFAULT`` to test the shared-memory path).
"""

from __future__ import annotations

import os

os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
