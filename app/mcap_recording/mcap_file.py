"""The MCAP file of a recording, and the process that writes it.

:class:`McapFile` follows MCAP's ``ros2`` profile as ``ros2 bag record -s mcap`` writes it:
schemas ``ros2msg`` (:mod:`~anticipate.app.mcap_recording.schemas`), messages ``cdr`` serialised
by ``mcap_ros2`` from dicts, each channel with its ``offered_qos_profiles``
(:mod:`~anticipate.app.mcap_recording.topics`), zstd-compressed chunks and a summary with
per-channel message counts. A metadata record ``provenance`` holds the run's provenance, each
top-level key's value as JSON text (:func:`read_provenance`).

Serialising in Python costs about as much as a simulation step, so by default the file is
written by a process of its own (:class:`FileProcess`, ``python -m
anticipate.app.mcap_recording.mcap_file PATH``): the run hands it batches of ``(topic, log time
ns, message dict)`` pickled on its stdin, and it encodes them on another core. At the end of its
stdin (the run closed it, or the run died) it finishes the file, so a recording stays readable,
and prints ``{"counts": {...}, "errors": {...}}`` as one JSON line.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import pickle
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO, Any, BinaryIO

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

# mcap_ros2's own encoder factory (what mcap_ros2.writer.Writer uses): its Writer cannot give a
# channel the metadata the ros2 profile requires, so the file is written with mcap's Writer
from mcap_ros2._dynamic import EncoderFunction, serialize_dynamic

from anticipate import __version__
from anticipate.app.mcap_recording.schemas import schema_text
from anticipate.app.mcap_recording.topics import offered_qos_profiles
from anticipate.app.mcap_recording.topics import topic as topic_named
from anticipate.errors import UserError

__all__ = ["PROVENANCE_RECORD", "CHUNK_BYTES", "PIPE_BYTES", "McapFile", "FileProcess", "serve", "read_provenance"]

PROVENANCE_RECORD = "provenance"
"""The name of the metadata record that holds the run's provenance."""

CHUNK_BYTES = 4 << 20
"""Messages per zstd-compressed chunk, bytes: consecutive tree snapshots differ little, so the more
of them a chunk holds, the better it compresses."""

PIPE_BYTES = 1 << 20
"""The pipe to the writing process holds this much (where the system lets it), bytes: the run
goes on while the process catches up with a burst (the map, a cost map)."""

Batch = list[tuple[str, int, dict]]


class McapFile:
    """An MCAP file being written (see the module).

    Args:
        output: The file's path, or a binary stream.
        provenance: The provenance record (metadata ``provenance``; None: none).

    Attributes:
        counts: Messages written per topic.
        errors: Messages that failed to serialise, per topic (not written).
    """

    def __init__(self, output: str | Path | BinaryIO, provenance: dict | None = None) -> None:
        self._own = isinstance(output, (str, Path))
        self._stream: Any = Path(output).open("wb") if isinstance(output, (str, Path)) else output
        self._writer = Writer(self._stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library=f"anticipate/{__version__} mcap-python")
        if provenance is not None:
            self._writer.add_metadata(PROVENANCE_RECORD, {str(k): json.dumps(v, sort_keys=True, default=str)
                                                           for k, v in provenance.items()})
        self._schemas: dict[str, tuple[int, EncoderFunction]] = {}
        self._channels: dict[str, tuple[int, EncoderFunction]] = {}
        self.counts: dict[str, int] = {}
        self.errors: dict[str, int] = {}
        self._finished = False

    def _channel(self, name: str) -> tuple[int, EncoderFunction]:
        found = self._channels.get(name)
        if found is None:
            topic = topic_named(name)
            schema = self._schemas.get(topic.type)
            if schema is None:
                text = schema_text(topic.type)
                schema_id = self._writer.register_schema(topic.type, "ros2msg", text.encode())
                schema = self._schemas[topic.type] = (schema_id, serialize_dynamic(topic.type, text)[topic.type])
            channel_id = self._writer.register_channel(name, "cdr", schema[0],
                                                       {"offered_qos_profiles": offered_qos_profiles(topic.qos)})
            found = self._channels[name] = (channel_id, schema[1])
        return found

    def write(self, name: str, log_ns: int, message: dict) -> None:
        """Writes one message of topic ``name`` (a topic of the table) logged at ``log_ns``."""
        channel_id, encode = self._channel(name)
        try:
            data = encode(message)
        except Exception:  # a value the schema cannot hold (mcap_ros2 raises many kinds): skipped
            self.errors[name] = self.errors.get(name, 0) + 1
            return
        sequence = self.counts.get(name, 0)
        self._writer.add_message(channel_id, log_time=log_ns, data=data, publish_time=log_ns, sequence=sequence)
        self.counts[name] = sequence + 1

    def finish(self) -> None:
        """Writes the summary and closes the file."""
        if not self._finished:
            self._finished = True
            self._writer.finish()
            if self._own:
                self._stream.close()


def serve(path: str | Path, source: BinaryIO, report: IO[str]) -> None:
    """The writing process's loop: the provenance (or None), then batches, pickled on ``source``
    until its end; the file is then finished and the counts printed on ``report``."""
    try:
        provenance = pickle.load(source)
    except EOFError:
        provenance = None
    file = McapFile(path, provenance)
    try:
        while True:
            try:
                batch: Batch = pickle.load(source)
            except EOFError:
                break
            for name, log_ns, message in batch:
                file.write(name, log_ns, message)
    finally:
        file.finish()
        report.write(json.dumps({"counts": file.counts, "errors": file.errors}) + "\n")
        report.flush()


class FileProcess:
    """The writing process (see the module), seen from the run.

    Args:
        path: The file.
        provenance: The provenance record.

    Raises:
        OSError: The process cannot be started.
    """

    def __init__(self, path: str | Path, provenance: dict | None = None) -> None:
        self.process = subprocess.Popen([sys.executable, "-m", __name__, str(path)], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE)
        assert self.process.stdin is not None
        self._stdin: IO[bytes] = self.process.stdin
        if hasattr(fcntl, "F_SETPIPE_SZ"):  # Linux: room for a few seconds of the run in the pipe
            with contextlib.suppress(OSError):
                fcntl.fcntl(self._stdin.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self.broken = False
        self.send(provenance)

    def send(self, item: Any) -> bool:
        """Hands ``item`` (a batch) over; False when the process is gone."""
        if self.broken:
            return False
        try:
            pickle.dump(item, self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._stdin.flush()
        except (BrokenPipeError, OSError):
            self.broken = True
        return not self.broken

    def close(self, timeout: float = 600.0) -> dict[str, dict[str, int]]:
        """Ends the input, waits for the file to be finished; returns its counts and errors
        (empty when the process failed)."""
        try:
            self._stdin.close()
        except OSError:
            pass
        assert self.process.stdout is not None
        out = self.process.stdout.read()
        self.process.stdout.close()
        self.process.wait(timeout)
        try:
            return dict(json.loads(out.decode().strip().splitlines()[-1]))
        except (ValueError, IndexError):
            return {"counts": {}, "errors": {}}


def read_provenance(path: str | Path) -> dict | None:
    """The provenance in a recording's metadata (None when it has none).

    Raises:
        UserError: The file cannot be read as MCAP.
    """
    try:
        with Path(path).open("rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == PROVENANCE_RECORD:
                    return {k: json.loads(v) for k, v in record.metadata.items()}
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read the recording's metadata: {exc}") from None
    return None


if __name__ == "__main__":
    # Ctrl-C reaches the whole process group: the run closes the pipe when it stops, and the
    # file is finished then (or at the pipe's end if the run died)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    serve(sys.argv[1], sys.stdin.buffer, sys.stdout)
