"""MCAP recordings of the bus: a writer that survives its disk, and a reader that keeps what a crash left.

:class:`McapRecorder` writes every payload it is given (a Zenoh key, the msgpack bytes, a log time)
into an MCAP file: one channel per (key, message type) pair with the key as topic and ``msgpack`` as
message encoding, one ``jsonschema`` schema per message type
(:func:`auv_mission.common.messages.schema_json`).
Payloads that are not valid messages (garbage a service answered with an error) are recorded too,
on a ``(key, "undecodable")`` channel.

The ``mcap`` Writer never writes the file itself: it writes into an in-memory spool, and
:meth:`McapRecorder.flush` (a background thread, every ``flush_interval_s``, and at close) ends the
chunk in progress and moves the spool's bytes to the file with ``pwrite``. The Writer hands the
spool whole records only, so what the file gets always ends on a record boundary: a process
killed with SIGKILL loses what it had not flushed (at most about ``flush_interval_s``), and the
file reads up to its last flushed chunk with :func:`read_recording` and with the ``mcap``
library's own ``NonSeekingReader`` alike.

The disk may fail (full, read-only, an I/O error, the file deleted while open): the recorder then
keeps recording into memory. A write that fails is cut back to the file's last whole record
(``ftruncate``, which works on a full disk), the bytes stay held, and the next flush tries again;
a file that cannot be created is created at the first flush that can; a file deleted while open
is written again at the same path from a fresh Writer (metadata, attachments, then every message
not yet in the deleted file: what that file held is gone). Held memory is bounded
(``max_held_bytes``): beyond it new messages are dropped and counted. Each fault, and writing
again after one, is told once to ``on_event`` as a :class:`StorageEvent` (the recorder process
prints it and publishes it). Pure file I/O: the Zenoh side lives elsewhere.
"""

from __future__ import annotations

import contextlib
import errno as errnos
import importlib.util
import json
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, cast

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
MAX_HELD_BYTES = 256 * 1024 * 1024
"""What a recorder holds in memory at most while it cannot write (messages beyond are dropped)."""
FAULT = "fault"
RECORDING = "recording"
"""The two kinds of :class:`StorageEvent` (and of the ``mission.event`` the recorder publishes)."""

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


class Files:
    """The file operations of :class:`McapRecorder`, the operating system's own; a seam where
    tests put faults (a full disk, a read-only folder)."""

    def open(self, path: Path) -> int:
        """Create (or empty) ``path``, its folder too, for writing; its descriptor."""
        path.parent.mkdir(parents=True, exist_ok=True)
        return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)

    def pwrite(self, fd: int, data: memoryview, offset: int) -> int:
        """Write ``data`` at ``offset``; how many bytes were written (maybe fewer)."""
        return os.pwrite(fd, data, offset)

    def truncate(self, fd: int, length_bytes: int) -> None:
        os.ftruncate(fd, length_bytes)

    def links(self, fd: int) -> int:
        """How many names the open file has: 0 once it was deleted."""
        return os.fstat(fd).st_nlink

    def close(self, fd: int) -> None:
        os.close(fd)


@dataclass(frozen=True)
class StorageEvent:
    """What :class:`McapRecorder` tells its owner about its file, once per change.

    ``kind`` :data:`FAULT`, ``reason`` one of ``create`` (the file could not be created),
    ``write`` (writing failed: full disk, I/O error, ...), ``deleted`` (the file was deleted while
    open: ``lost_*`` is what it held), ``cap`` (``held_bytes`` reached the cap: new messages are
    dropped), ``close`` (closing, ``held_*`` could not be written); or ``kind`` :data:`RECORDING`,
    ``reason`` ``resumed``: writing again after ``since_s`` seconds, ``written_bytes`` of what it
    held written, ``dropped_messages`` lost to the cap meanwhile. ``held_bytes`` is the memory
    held for the file (the MCAP bytes not yet in it and the messages kept for a rewrite),
    ``file_bytes`` what the file holds for sure.
    """

    kind: str
    reason: str
    path: Path
    error: str = ""
    errno: int | None = None
    since_s: float = 0.0
    held_bytes: int = 0
    held_messages: int = 0
    written_bytes: int = 0
    dropped_messages: int = 0
    lost_bytes: int = 0
    lost_messages: int = 0
    file_bytes: int = 0
    retry_s: float = 0.0

    @property
    def message(self) -> str:
        """One line for a log, naming the path and the OS error."""
        held = f"{self.held_messages} messages ({self.held_bytes} bytes in memory)"
        again = f"trying again every {self.retry_s:g} s"
        if self.reason == "create":
            return f"cannot create {self.path}: {self.error}; holding {held}, {again}"
        if self.reason == "write":
            return (
                f"cannot write {self.path}: {self.error}; it keeps its first {self.file_bytes} bytes "
                f"(every chunk written before); holding {held}, {again}"
            )
        if self.reason == "deleted":
            return (
                f"{self.path} was deleted while being written: the {self.lost_messages} messages "
                f"({self.lost_bytes} bytes) it held are gone; writing it again, from the {held} "
                "not yet written"
            )
        if self.reason == "cap":
            return (
                f"cannot write {self.path} and holding {self.held_bytes} bytes in memory, the most it "
                "may hold: new messages are dropped until it can write again"
            )
        if self.reason == "close":
            return (
                f"closing {self.path}: {held} could not be written ({self.error}); the file ends at its "
                f"last written chunk ({self.file_bytes} bytes, no footer)"
            )
        return (
            f"writing {self.path} again after {self.since_s:.1f} s: wrote the {held} it held "
            f"({self.written_bytes} bytes of MCAP); {self.dropped_messages} messages dropped meanwhile"
        )

    def detail(self) -> dict[str, Any]:
        """The ``detail`` of the recorder's ``mission.event`` (docs/contracts.md, mission events)."""
        out: dict[str, Any] = {"source": "recorder", "reason": self.reason, "path": str(self.path)}
        if self.kind == FAULT:
            out |= {
                "error": self.error,
                "errno": self.errno,
                "errno_name": errnos.errorcode.get(self.errno or 0, ""),
            }
        else:
            out |= {"since_s": round(self.since_s, 3), "written_bytes": self.written_bytes}
        out |= {
            "held_bytes": self.held_bytes,
            "held_messages": self.held_messages,
            "dropped_messages": self.dropped_messages,
            "file_bytes": self.file_bytes,
        }
        if self.reason == "deleted":
            out |= {"lost_bytes": self.lost_bytes, "lost_messages": self.lost_messages}
        return out


@dataclass(frozen=True)
class _Block:
    """Bytes of the Writer's stream between two flushes (whole records), and the messages in them."""

    data: bytes
    messages: int
    payload_bytes: int


class _Spool:
    """The stream the ``mcap`` Writer writes to: held in memory until :meth:`McapRecorder.flush`
    moves it to the file. ``tell`` is the offset the file will have (what it holds plus what is
    held), which the Writer puts in its indexes."""

    def __init__(self) -> None:
        self.file_bytes = 0
        """Bytes the file holds for sure: the offset of the first held byte."""
        self.blocks: deque[_Block] = deque()
        self.blocks_bytes = 0
        self._parts: list[bytes] = []
        self._parts_bytes = 0

    def write(self, data: bytes) -> int:
        if data:
            self._parts.append(bytes(data))
            self._parts_bytes += len(data)
        return len(data)

    def tell(self) -> int:
        return self.file_bytes + self.blocks_bytes + self._parts_bytes

    def flush(self) -> None:
        """Nothing: the bytes leave in :meth:`McapRecorder.flush`."""

    @property
    def held_bytes(self) -> int:
        return self.blocks_bytes + self._parts_bytes

    def seal(self, messages: int, payload_bytes: int) -> None:
        """What was written since the last seal becomes one block (it ends on a record boundary
        when the Writer was just flushed), holding the ``messages`` given meanwhile."""
        if not self._parts and not messages:
            return
        block = _Block(b"".join(self._parts), messages, payload_bytes)
        self._parts.clear()
        self._parts_bytes = 0
        self.blocks.append(block)
        self.blocks_bytes += len(block.data)


@dataclass
class _Trouble:
    """Since when the recorder could not write (or dropped messages), and what it reported."""

    since: float
    errno: int | None = None
    error: str = ""
    dropped_messages: int = 0
    cap_reported: bool = False


def _error_text(exc: OSError) -> str:
    """``[Errno 28] No space left on device`` (without the file name, given apart)."""
    if exc.errno is None:
        return str(exc) or type(exc).__name__
    return f"[Errno {exc.errno}] {exc.strerror or os.strerror(exc.errno)}"


_Held = tuple[str, str, bytes, int]
"""A message not yet in the file for sure: key, type name, payload, log time (ns)."""


class McapRecorder:
    """Records bus payloads into the MCAP file ``path`` (module docstring); thread-safe.

    ``metadata`` (name -> string map) and ``attachments`` (name, media type, data) come first in
    the file (and again in a file written anew after it was deleted). :meth:`write` may be called
    from any thread (Zenoh callbacks); :meth:`close` finishes the file (summary, footer), never
    raises on a bad disk and reports what it could not write. Writes after :meth:`close` are
    dropped and counted in :attr:`dropped_after_close` (a late callback must not raise).
    ``on_event`` is called with each :class:`StorageEvent`, outside the recorder's lock (it may
    call :meth:`write`) and only from the constructor, :meth:`flush` (the flush thread) and
    :meth:`close`, never from :meth:`write` (a Zenoh callback); without it the events are logged.
    ``files``: the file operations (:class:`Files`).
    """

    def __init__(
        self,
        path: Path,
        metadata: dict[str, dict[str, str]],
        attachments: Sequence[tuple[str, str, bytes]] = (),
        *,
        flush_interval_s: float = 1.0,
        max_held_bytes: int = MAX_HELD_BYTES,
        on_event: Callable[[StorageEvent], None] | None = None,
        files: Files | None = None,
    ) -> None:
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s = {flush_interval_s!r}: must be > 0")
        if not max_held_bytes > 0:
            raise ValueError(f"max_held_bytes = {max_held_bytes!r}: must be > 0")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self.max_held_bytes = int(max_held_bytes)
        self._metadata = {name: dict(data) for name, data in metadata.items()}
        self._attachments = [(name, media_type, bytes(blob)) for name, media_type, blob in attachments]
        self._on_event = on_event
        self._files = files if files is not None else Files()
        self._lock = threading.Lock()
        self._report_lock = threading.Lock()
        self._queued: list[StorageEvent] = []
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._counts: dict[str, int] = {}
        self._messages_written = 0
        self._dropped = 0
        self._dropped_over_cap = 0
        self._lost_messages = 0
        self._closed = False
        self._fd: int | None = None
        self._truncate_owed = False
        self._held: deque[_Held] = deque()
        self._held_payload_bytes = 0
        self._unsealed_messages = 0
        self._unsealed_payload_bytes = 0
        self._file_messages = 0
        self._trouble: _Trouble | None = None
        self._spool = _Spool()
        self._writer = self._start_file({})
        with self._lock:
            events = self._drain()
        self._report(events)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._thread.start()

    @property
    def messages_written(self) -> int:
        """How many payloads were recorded (undecodable ones included; not those dropped)."""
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
    def dropped_messages(self) -> int:
        """Payloads dropped because ``max_held_bytes`` were held (the disk could not keep up)."""
        with self._lock:
            return self._dropped_over_cap

    @property
    def lost_messages(self) -> int:
        """Payloads that were in a file deleted while it was written (gone with it)."""
        with self._lock:
            return self._lost_messages

    @property
    def held_bytes(self) -> int:
        """Memory held for the file: MCAP bytes not yet in it, and the messages kept for a rewrite."""
        with self._lock:
            return self._held_bytes()

    @property
    def file_bytes(self) -> int:
        """Bytes the file holds for sure (whole records)."""
        with self._lock:
            return self._spool.file_bytes

    @property
    def faulted(self) -> bool:
        """Whether the recorder cannot write its file now (or dropped messages since it last could)."""
        with self._lock:
            return self._trouble is not None

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def _held_bytes(self) -> int:
        return self._spool.held_bytes + self._held_payload_bytes

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Records ``payload`` received on ``key`` at ``log_time_ns`` (ns since the Unix epoch).

        The payload is decoded only to find its type; one that does not decode goes to the
        ``(key, "undecodable")`` channel. Never raises on the payload's content, nor on the disk:
        with ``max_held_bytes`` held the payload is dropped (counted, reported once).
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
            if self._held_bytes() + len(data) > self.max_held_bytes:
                self._dropped_over_cap += 1
                trouble = self._trouble_now()
                trouble.dropped_messages += 1
                if not trouble.cap_reported:  # told at the next flush: never from a bus callback
                    trouble.cap_reported = True
                    self._queued.append(self._event(FAULT, "cap"))
            else:
                self._add(key, type_name, data, log_time_ns)
                self._held.append((key, type_name, data, log_time_ns))
                self._held_payload_bytes += len(data)
                self._unsealed_messages += 1
                self._unsealed_payload_bytes += len(data)
                self._messages_written += 1
                self._counts[type_name] = self._counts.get(type_name, 0) + 1

    def _add(self, key: str, type_name: str, data: bytes, log_time_ns: int) -> None:
        """The message into the Writer (into the spool: memory only); lock held."""
        channel_id = self._channel(key, type_name)
        self._writer.add_message(
            channel_id=channel_id, log_time=log_time_ns, data=data, publish_time=log_time_ns
        )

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

    def _start_file(self, storage: dict[str, str]) -> Writer:
        """A fresh spool and Writer: header, metadata (``storage`` as one more, when given),
        attachments, then every message held, sealed as one block; lock held (or in ``__init__``)."""
        self._spool = _Spool()
        # The Writer calls write, tell and flush alone (not a RawIOBase: it would buffer it again).
        writer = Writer(cast("IO[bytes]", self._spool), compression=_compression())
        self._writer = writer
        self._schemas.clear()
        self._channels.clear()
        writer.start(profile="", library=LIBRARY)
        now = time.time_ns()
        for name, entries in self._metadata.items():
            writer.add_metadata(name, dict(entries))
        if storage:
            writer.add_metadata("storage", storage)
        for name, media_type, blob in self._attachments:
            writer.add_attachment(create_time=now, log_time=now, name=name, media_type=media_type, data=blob)
        for key, type_name, payload, log_time_ns in self._held:
            self._add(key, type_name, payload, log_time_ns)
        writer.flush()
        self._spool.seal(len(self._held), self._held_payload_bytes)
        self._unsealed_messages = self._unsealed_payload_bytes = 0
        self._file_messages = 0
        return writer

    def flush(self) -> None:
        """Ends the chunk in progress and moves everything held to the file, so a reader sees it.

        ``mcap.writer.Writer.flush`` (mcap >= 1.3) finishes the current chunk (with its message
        indexes) into the spool (it writes nothing when the chunk holds no message); the held
        blocks then go to the file in order, each with ``pwrite`` at its offset. A failure cuts
        the file back to its last whole block and keeps the rest held (module docstring). There is
        no fsync: a killed process loses nothing the kernel already has; power loss is not covered.
        """
        with self._lock:
            if self._closed:
                return
            self._writer.flush()
            self._seal()
            events = self._take_queued() + self._drain()
        self._report(events)

    def _take_queued(self) -> list[StorageEvent]:
        """The events :meth:`write` found (lock held), to report with the next flush's."""
        queued, self._queued = self._queued, []
        return queued

    def _seal(self) -> None:
        self._spool.seal(self._unsealed_messages, self._unsealed_payload_bytes)
        self._unsealed_messages = self._unsealed_payload_bytes = 0

    def _trouble_now(self) -> _Trouble:
        if self._trouble is None:
            self._trouble = _Trouble(since=time.monotonic())
        return self._trouble

    def _event(self, kind: str, reason: str, **fields: Any) -> StorageEvent:
        """A :class:`StorageEvent` with what is held now; lock held."""
        now: dict[str, Any] = {
            "held_bytes": self._held_bytes(),
            "held_messages": len(self._held),
            "file_bytes": self._spool.file_bytes,
            "retry_s": self.flush_interval_s,
            "dropped_messages": self._trouble.dropped_messages if self._trouble is not None else 0,
        }
        return StorageEvent(kind, reason, self.path, **(now | fields))

    def _drain(self, check_deleted: bool = True) -> list[StorageEvent]:
        """Move the held blocks to the file, creating it (or writing it again if it was deleted)
        first; the events to report. Lock held."""
        events: list[StorageEvent] = []
        if check_deleted and self._fd is not None and self._deleted():
            lost_bytes, lost_messages = self._spool.file_bytes, self._file_messages
            self._lost_messages += lost_messages
            self._close_fd()
            self._trouble_now().errno = None  # a new file that cannot be written is told again
            fields = {"error": "the file was deleted while being written", "errno": errnos.ENOENT}
            events.append(
                self._event(FAULT, "deleted", lost_bytes=lost_bytes, lost_messages=lost_messages, **fields)
            )
            storage = {
                "rewritten_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "reason": "the file was deleted while being written; what it held is gone",
                "lost_messages": str(lost_messages),
                "lost_bytes": str(lost_bytes),
            }
            self._start_file(storage)
        held_bytes, held_messages = self._held_bytes(), len(self._held)
        written_bytes = 0
        try:
            if self._fd is None and self._spool.blocks:
                self._fd = self._files.open(self.path)
            while self._spool.blocks:
                assert self._fd is not None
                block = self._spool.blocks[0]
                self._write_all(self._fd, block.data, self._spool.file_bytes)
                self._spool.blocks.popleft()
                self._spool.blocks_bytes -= len(block.data)
                self._spool.file_bytes += len(block.data)
                written_bytes += len(block.data)
                self._file_messages += block.messages
                self._held_payload_bytes -= block.payload_bytes
                for _ in range(block.messages):
                    self._held.popleft()
            if self._truncate_owed and self._fd is not None:
                self._files.truncate(self._fd, self._spool.file_bytes)
                self._truncate_owed = False
        except OSError as exc:
            self._cut_back()
            reason = "create" if self._fd is None else "write"
            trouble = self._trouble_now()
            if trouble.errno != exc.errno:  # once per fault, not once per flush
                trouble.errno, trouble.error = exc.errno, _error_text(exc)
                events.append(self._event(FAULT, reason, error=trouble.error, errno=exc.errno))
            return events
        if self._trouble is not None:
            since_s = time.monotonic() - self._trouble.since
            events.append(
                self._event(
                    RECORDING,
                    "resumed",
                    since_s=since_s,
                    written_bytes=written_bytes,
                    held_bytes=held_bytes,
                    held_messages=held_messages,
                )
            )
            self._trouble = None
        return events

    def _write_all(self, fd: int, data: bytes, offset: int) -> None:
        """All of ``data`` at ``offset`` (a write may take fewer bytes than it was given)."""
        view = memoryview(data)
        done = 0
        while done < len(view):
            n = self._files.pwrite(fd, view[done:], offset + done)
            if n <= 0:
                raise OSError(errnos.EIO, "the write took no bytes")
            done += n

    def _cut_back(self) -> None:
        """After a failed write: the file back to its last whole block (a partial one removed)."""
        if self._fd is None:
            return
        try:
            self._files.truncate(self._fd, self._spool.file_bytes)
            self._truncate_owed = False
        except OSError:  # the next write starts at the same offset with the same bytes anyway
            self._truncate_owed = True

    def _deleted(self) -> bool:
        assert self._fd is not None
        try:
            return self._files.links(self._fd) == 0
        except OSError:
            return False

    def _close_fd(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self._files.close(self._fd)
            self._fd = None

    def _flush_loop(self) -> None:
        """The background thread: flushes every ``flush_interval_s`` (a no-op when nothing is new
        and nothing held, but for a look whether the file was deleted)."""
        while not self._stop.wait(self.flush_interval_s):
            try:
                self.flush()
            except Exception:  # a bug must not end the recording: log it, try again next time
                _log.exception("flushing %s failed", self.path)

    def _report(self, events: list[StorageEvent]) -> None:
        """Tell ``on_event`` (or the log), outside the recorder's lock; its errors are logged."""
        if not events:
            return
        with self._report_lock:
            for event in events:
                if self._on_event is None:
                    _log.warning("%s", event.message)
                    continue
                try:
                    self._on_event(event)
                except Exception:
                    _log.exception("reporting %s failed", event.message)

    def close(self) -> None:
        """Stops the flush thread and finishes the file (summary and footer); idempotent.

        On a bad disk it tries once more (the data, then the summary) and reports what could not
        be written (:class:`StorageEvent` ``close``): the file then ends at its last written
        chunk, without footer. Never raises on the disk.
        """
        if self._closed:
            return
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.flush()
            self._seal()
            events = self._take_queued() + self._drain()
            self._writer.finish()
            self._seal()
            events += self._drain(check_deleted=False)
            if self._spool.blocks and self._trouble is not None:
                trouble = self._trouble
                events.append(self._event(FAULT, "close", error=trouble.error, errno=trouble.errno))
            self._close_fd()
        self._report(events)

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
    The ``mcap`` library reads such a file the same way with
    ``NonSeekingReader(f).iter_messages(log_time_order=False)`` (every message of the complete
    records, then it raises at the cut); its ``make_reader`` needs the footer and raises at once.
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
