"""Figures drawn by a second Python process (`Drawer`), which imports matplotlib while this process
works: a command's figure then costs its drawing, not also the import (0.45 s of the warm
`sweep --preset large --engine analytic` on one H100).

`main` (also `python -m spong_mj.drawing`) is that process: it imports `spong_mj.plots` (matplotlib, xarray
for the maps it is sent, JAX for the laws' documented gains), then reads requests (length-prefixed
pickles) on stdin and writes each reply on stdout until stdin closes.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import subprocess
import sys
from pathlib import Path

DRAWINGS = ("plot_map",)  # the functions of spong_mj.plots a Drawer runs
_LENGTH = struct.Struct("<Q")


def _pickled(value) -> bytes | None:
    """value pickled, or None where it cannot be (or its pickle cannot be read back)."""
    try:
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        pickle.loads(data)
    except Exception:  # noqa: BLE001 - whatever pickling raises: the caller has a way without it
        return None
    return data


def _send(stream, data: bytes) -> None:
    stream.write(_LENGTH.pack(len(data)) + data)
    stream.flush()


def _receive(stream):
    """The next value, or EOFError when the stream ends (or ends within a value)."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        raise EOFError
    size = _LENGTH.unpack(head)[0]
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


class Drawer:
    """A Python process, started here, that imports `spong_mj.plots` (matplotlib) at once and then
    waits; `plot_map(ds, path)` draws there exactly what `spong_mj.plots.plot_map` draws here (the same
    file), returning its path or raising its exception.  Where the process cannot start or has died,
    the drawing is done in this process.  `close()` (or leaving a `with` block) ends the process.

    process=False: no process, every drawing in this one.  `Drawer.useful()`: whether a process saves
    time, i.e. matplotlib is not imported in this one yet.
    """

    def __init__(self, process: bool = True):
        self._process, self._drawing = None, False
        if not process:
            return
        # this process's module path, so that it imports the same spong_mj and plots
        start = "import sys; sys.path[:] = sys.argv[1:]; from spong_mj.drawing import main; main()"
        try:
            self._process = subprocess.Popen([sys.executable, "-c", start, *sys.path], stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, start_new_session=True)  # Ctrl-C: this one's
        except OSError:
            self._process = None

    @property
    def pid(self) -> int | None:
        """The drawing process's id; None where drawings are made in this process."""
        return None if self._process is None else self._process.pid

    @staticmethod
    def useful() -> bool:
        return "matplotlib.figure" not in sys.modules

    def plot_map(self, ds, path: str | Path) -> Path:
        return self._draw("plot_map", ds, path)

    def _draw(self, name: str, *args):
        request = None if self._process is None else _pickled((os.getcwd(), name, args))
        if request is not None:  # else: no process, or arguments that cannot be sent: drawn here
            self._drawing = True
            try:
                _send(self._process.stdin, request)
                outcome, value = _receive(self._process.stdout)
            except (OSError, EOFError):  # the process died: draw here
                self._drawing = False
                self.close()
            else:
                self._drawing = False
                if outcome == "raised":
                    raise value
                return value
        from spong_mj import plots

        return getattr(plots, name)(*args)

    def close(self) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        try:
            process.stdin.close()
        except OSError:  # a request cut off when the process died: its unsent rest is dropped
            pass
        if self._drawing:  # left while waiting (Ctrl-C): interrupted, the drawing removes its temporary file
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        process.kill()  # idle, or still importing: nothing of its own to finish
        process.wait()
        process.stdout.close()

    def __enter__(self) -> "Drawer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def serve(requests, replies) -> None:
    """Answer (folder, name, args) requests, each run in that working folder, with ('returned', value) or
    ('raised', exception) until the requests end."""
    import xarray  # noqa: F401 - what unpickling the maps needs, imported before they come

    from spong_mj import plots

    while True:
        try:
            folder, name, args = _receive(requests)
        except EOFError:
            return
        try:
            os.chdir(folder)  # relative paths mean what they mean to the asking process
            if name not in DRAWINGS:
                raise ValueError(f"spong_mj.drawing: {name!r} is not one of {', '.join(DRAWINGS)}")
            reply = ("returned", getattr(plots, name)(*args))
        except Exception as exc:  # noqa: BLE001 - it is raised in the process that asked
            reply = ("raised", exc)
        data = _pickled(reply)
        if data is None:  # an exception (or a value) that cannot be pickled: its text
            data = _pickled(("raised", RuntimeError(f"{type(reply[1]).__name__}: {reply[1]}")))
        _send(replies, data)


def main() -> None:
    """Serve stdin's requests, the replies on stdout (what the drawing prints goes to stderr), at a lower
    priority: where cores are few, the asking process's own work goes first."""
    os.nice(10)
    replies = sys.stdout.buffer
    sys.stdout = sys.stderr
    try:
        serve(sys.stdin.buffer, replies)
    except KeyboardInterrupt:  # sent by Drawer.close while drawing: the asking process has gone on
        pass


if __name__ == "__main__":
    main()
