"""MCAP recordings of the bus: a crash-tolerant writer and a reader that keeps what a crash left.

:class:`McapRecorder` writes every payload it is given (a Zenoh key, the msgpack bytes, a log time)
into an MCAP file: one channel per (key, message type) pair with the key as topic and ``msgpack`` as
message encoding, one ``jsonschema`` schema per message type
(:func:`auv_mission.common.messages.schema_json`).
Payloads that are not valid messages (garbage a service answered with an error) are recorded too,
on a ``(key, "undecodable")`` channel. A background thread ends the current chunk every
``flush_interval_s`` when something new was written, so a process killed with SIGKILL loses at
most about that much; :func:`read_recording` reads such a cut-short file up to its last complete
chunk. Pure file I/O: the Zenoh side lives elsewhere.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from mcap.records import Attachment, Channel, Footer, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from auv_mission.common.messages import Message, MessageError, decode, schema_json
from auv_mission.common.validation import InputError

_log = logging.getLogger(__name__)

LIBRARY = "auv-mission"
MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
UNDECODABLE = "undecodable"
"""The message type name of payloads that do not decode (their channel is ``(key, "undecodable")``)."""
UNDECODABLE_SCHEMA = "auv.undecodable"
UNDECODABLE_ENCODING = "application/octet-stream"
"""Message encoding of the undecodable channels: their bytes need not be msgpack at all."""
MCAP_MAGIC = b"\x89MCAP0\r\n"

_UNDECODABLE_SCHEMA_JSON = json.dumps(
    {
        "title": UNDECODABLE_SCHEMA,
        "description": "Not a valid auv-mission message: the raw bytes received.",
        "type": "string",
        "contentMediaType": "application/octet-stream",
    },
    sort_keys=True,
).encode()


def _compression() -> CompressionType:
    """zstd when ``zstandard`` is importable (mcap depends on it), else lz4, else none."""
    if importlib.util.find_spec("zstandard") is not None:
        return CompressionType.ZSTD
    if importlib.util.find_spec("lz4") is not None:
        return CompressionType.LZ4
    return CompressionType.NONE


class McapRecorder:
    """Records bus payloads into the MCAP file ``path`` (module docstring); thread-safe.

    ``metadata`` (name -> string map) and ``attachments`` (name, media type, data) are written at
    once, at the start of the file. :meth:`write` may be called from any thread (Zenoh callbacks);
    :meth:`close` finishes the file (summary, footer). Writes after :meth:`close` are dropped and
    counted in :attr:`dropped_after_close` (a late callback must not raise).
    """

    def __init__(
        self,
        path: Path,
        metadata: dict[str, dict[str, str]],
        attachments: Sequence[tuple[str, str, bytes]] = (),
        *,
        flush_interval_s: float = 1.0,
    ) -> None:
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s = {flush_interval_s!r}: must be > 0")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._counts: dict[str, int] = {}
        self._messages_written = 0
        self._dropped = 0
        self._dirty = False
        self._closed = False
        self._stream: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        try:
            self._writer = Writer(self._stream, compression=_compression())
            self._writer.start(profile="", library=LIBRARY)
            now = time.time_ns()
            for name, data in metadata.items():
                self._writer.add_metadata(name, dict(data))
            for name, media_type, blob in attachments:
                self._writer.add_attachment(
                    create_time=now, log_time=now, name=name, media_type=media_type, data=bytes(blob)
                )
            self._writer.flush()
        except BaseException:
            self._stream.close()
            raise
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._thread.start()

    @property
    def messages_written(self) -> int:
        """How many payloads were recorded (undecodable ones included)."""
        with self._lock:
            return self._messages_written

    @property
    def type_counts(self) -> dict[str, int]:
        """Payloads recorded per message type name (``"undecodable"`` for the garbage), a copy."""
        with self._lock:
            return dict(self._counts)

    @property
    def dropped_after_close(self) -> int:
        """Payloads given to :meth:`write` after :meth:`close` (not recorded)."""
        with self._lock:
            return self._dropped

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Records ``payload`` received on ``key`` at ``log_time_ns`` (ns since the Unix epoch).

        The payload is decoded only to find its type; one that does not decode goes to the
        ``(key, "undecodable")`` channel. Never raises on the payload's content.
        """
        if log_time_ns < 0:
            raise ValueError(f"log_time_ns = {log_time_ns}: must be >= 0")
        data = bytes(payload)
        try:
            type_name = decode(data).type
        except MessageError:
            type_name = UNDECODABLE
        with self._lock:
            if self._closed:
                self._dropped += 1
                return
            channel_id = self._channel(key, type_name)
            self._writer.add_message(
                channel_id=channel_id, log_time=log_time_ns, data=data, publish_time=log_time_ns
            )
            self._messages_written += 1
            self._counts[type_name] = self._counts.get(type_name, 0) + 1
            self._dirty = True

    def _channel(self, key: str, type_name: str) -> int:
        """The channel of ``(key, type_name)``, registered (with its schema) on first use; lock held."""
        channel_id = self._channels.get((key, type_name))
        if channel_id is not None:
            return channel_id
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            if type_name == UNDECODABLE:
                schema_id = self._writer.register_schema(
                    UNDECODABLE_SCHEMA, SCHEMA_ENCODING, _UNDECODABLE_SCHEMA_JSON
                )
            else:
                schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING, schema_json(type_name))
            self._schemas[type_name] = schema_id
        encoding = UNDECODABLE_ENCODING if type_name == UNDECODABLE else MESSAGE_ENCODING
        channel_id = self._writer.register_channel(key, encoding, schema_id)
        self._channels[(key, type_name)] = channel_id
        return channel_id

    def flush(self) -> None:
        """Ends the chunk in progress and writes it out, so a reader of the file sees it.

        ``mcap.writer.Writer.flush`` (mcap >= 1.3) finishes the current chunk (with its message
        indexes) and flushes the stream; it writes nothing when the chunk holds no message. There
        is no fsync: a killed process loses nothing the kernel already has; power loss is not covered.
        """
        with self._lock:
            if not self._closed:
                self._writer.flush()
                self._dirty = False

    def _flush_loop(self) -> None:
        """The background thread: flushes every ``flush_interval_s`` when something new was written."""
        while not self._stop.wait(self.flush_interval_s):
            with self._lock:
                if self._closed or not self._dirty:
                    continue
                try:
                    self._writer.flush()
                except OSError as exc:  # disk full, ...: keep recording in memory, try again later
                    _log.warning("flushing %s failed: %s", self.path, exc)
                    continue
                self._dirty = False

    def close(self) -> None:
        """Stops the flush thread and finishes the file (summary and footer); idempotent."""
        if self._closed:
            return
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._stream.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


@dataclass(frozen=True)
class RecordedMessage:
    """One recorded payload: when, on which key, of which type (``"undecodable"``: garbage)."""

    log_time_ns: int
    key: str
    type: str
    payload: bytes

    @property
    def message(self) -> Message | None:
        """The payload decoded (again at each access), or ``None`` when it is not a valid message."""
        try:
            return decode(self.payload)
        except MessageError:
            return None


@dataclass(frozen=True)
class Recording:
    """What :func:`read_recording` found: messages in file order, metadata and attachments by name.

    ``complete`` is False when the file ends before its footer (a crash, or a recorder still
    open); ``warning`` then says how much was read and why it stopped ("" when complete).
    """

    messages: list[RecordedMessage]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool
    warning: str


def _type_name(schema: Schema | None) -> str:
    """The message type name of a channel from its schema (the recorder names schemas by type)."""
    if schema is None:
        return ""
    return UNDECODABLE if schema.name == UNDECODABLE_SCHEMA else schema.name


class _Accumulator:
    """The records of one file read in order, and how far the reading got."""

    def __init__(self) -> None:
        self.messages: list[RecordedMessage] = []
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.footer = False

    def add(self, record: Any) -> None:
        """Takes one record; raises ValueError on a reference to an unknown schema or channel."""
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            if record.schema_id != 0 and record.schema_id not in self.schemas:
                raise ValueError(f"channel {record.id} refers to unknown schema {record.schema_id}")
            schema = self.schemas.get(record.schema_id)
            self.channels[record.id] = (record.topic, _type_name(schema))
        elif isinstance(record, McapMessage):
            if record.channel_id not in self.channels:
                raise ValueError(f"message on unknown channel {record.channel_id}")
            key, type_name = self.channels[record.channel_id]
            self.messages.append(RecordedMessage(record.log_time, key, type_name, bytes(record.data)))
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Attachment):
            self.attachments[record.name] = bytes(record.data)
        elif isinstance(record, Footer):
            self.footer = True


def piece_path(path: Path, piece: int) -> Path:
    """The file of piece ``piece`` of the recording ``path``: ``mission.mcap``, ``mission.1.mcap``, ..."""
    return path if piece == 0 else path.with_name(f"{path.stem}.{piece}{path.suffix}")


def pieces_of(path: Path) -> list[Path]:
    """The files of the recording ``path``: it, then each piece a restarted recorder wrote after it."""
    found = [path]
    while piece_path(path, len(found)).is_file():
        found.append(piece_path(path, len(found)))
    return found


def read_recording(path: Path) -> Recording:
    """The recording ``path``, joined with the pieces a restarted recorder wrote after it
    (:func:`pieces_of`): the messages of every piece in order, the metadata and attachments of the
    first. ``complete`` when the last piece is; ``warning`` names each piece cut short."""
    parts = [read_piece(p) for p in pieces_of(Path(path))]
    if len(parts) == 1:
        return parts[0]
    warnings = [p.warning for p in parts if p.warning]
    joined = f"{path}: joined {len(parts)} pieces written by a restarted recorder"
    return Recording(
        [m for p in parts for m in p.messages],
        parts[0].metadata,
        parts[0].attachments,
        parts[-1].complete,
        "; ".join([joined, *warnings]) if not parts[-1].complete or warnings else "",
    )


def read_piece(path: Path) -> Recording:
    """The recording in the one MCAP file ``path``, complete or cut short by a crash.

    The file is read front to back without its summary (``mcap.stream_reader.StreamReader``, the
    record iterator under ``NonSeekingReader``, used directly because a ``NonSeekingReader``
    allows one query only and this needs messages, metadata and attachments in one pass). The
    first error (end of file inside a record, a bad chunk) stops the reading: everything before
    it is kept, ``complete`` is False and ``warning`` says how many messages and bytes were read.
    A file that does not start with the MCAP magic, or cannot be opened, raises
    :class:`auv_mission.common.validation.InputError`.
    """
    path = Path(path)
    try:
        stream = open(path, "rb")  # noqa: SIM115 (closed below)
    except FileNotFoundError as exc:
        raise InputError(str(path), "(missing)", "no such file") from exc
    except OSError as exc:
        raise InputError(str(path), "(unreadable)", f"cannot be read ({exc.strerror or exc})") from exc
    with stream:
        size = path.stat().st_size
        head = stream.read(len(MCAP_MAGIC))
        if not MCAP_MAGIC.startswith(head):
            raise InputError(str(path), head, "not an MCAP file (bad magic)")
        stream.seek(0)
        found = _Accumulator()
        good_bytes = 0
        problem = ""
        try:
            for record in StreamReader(stream, record_size_limit=max(size, 1)).records:
                found.add(record)
                good_bytes = stream.tell()
        except Exception as exc:  # the mcap reader raises many unrelated types on a cut file
            problem = str(exc) or type(exc).__name__
        complete = found.footer and not problem
        if complete:
            good_bytes = size
            warning = ""
        else:
            if not problem:
                problem = "no footer"
            warning = (
                f"{path}: recording cut short: read {len(found.messages)} messages from the first "
                f"{good_bytes} of {size} bytes (stopped at: {problem})"
            )
    return Recording(found.messages, found.metadata, found.attachments, complete, warning)


__all__ = [
    "UNDECODABLE",
    "UNDECODABLE_SCHEMA",
    "McapRecorder",
    "RecordedMessage",
    "Recording",
    "read_recording",
]
