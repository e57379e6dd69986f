"""Teleoperation teacher: one key per action from the terminal.

    w forward   s backward   d turn right   a turn left   space STOP (emergency)   q quit

`KeyboardTeacher` is a teacher callable `(state) -> int` for `imitq teach --teacher keyboard`. A reader thread takes
every key as it is typed, so the emergency stop works at any time, also while an action is being held: space calls
`emergency_stop_all()` (STOP goes out at once and the running episode ends as "aborted"); pressed while the teacher is
waiting for a key, it also raises EmergencyStop. q (or end of input) raises OperatorQuit. An operator console on the
same terminal reads its lines through the teacher (`read_line`); while a line is typed, space is a space and Ctrl-C
is the emergency stop (the robot is stopped then anyway: measurements come after STOP). Keys count as typed, lower
case (W with caps lock on is an unknown key), and a terminal's escape sequences (the arrow keys, function keys,
Alt+key) are dropped whole. On a terminal the keys are read unbuffered (cbreak mode, restored on close); any text
stream can be injected instead (tests).
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, TextIO

from tasks.hardware.errors import EmergencyStop, OperatorQuit
from tasks.hardware.executor import ACTIONS, emergency_stop_all

_ACTIVE: list[KeyboardTeacher] = []  # open teachers; a console on the same stream reads its lines through one


def active_reader(stream: object) -> KeyboardTeacher | None:
    """The open KeyboardTeacher reading `stream`, if any (the operator console then reads lines through it)."""
    for teacher in reversed(_ACTIVE):
        if teacher._in is stream:
            return teacher
    return None


KEYS: dict[str, int] = {"w": 0, "s": 1, "d": 2, "a": 3}
STOP_KEY, QUIT_KEY = " ", "q"
_IGNORED = "\r\n\t"
ESC = "\x1b"  # starts a terminal's escape sequence: an arrow key is ESC [ A, one character at a time
_EOF = object()


class KeyboardTeacher:
    """Reads one key per action; see the module docstring for the keys."""

    def __init__(self, input: TextIO | None = None, output: TextIO | None = None, *,
                 on_emergency: Callable[[], Any] = emergency_stop_all, prompt: bool = True) -> None:
        self._in = input if input is not None else sys.stdin
        self._out = output if output is not None else sys.stderr
        self._on_emergency = on_emergency
        self._prompt = prompt
        self._keys: queue.Queue[object] = queue.Queue()
        self._waiting = threading.Event()
        self._line_mode = threading.Event()
        self._line_lock = threading.Lock()
        self._line_depth = 0
        self.emergencies = 0
        self._restore: Callable[[], None] | None = None
        self._closed = threading.Event()
        self._cbreak()
        self._reader = threading.Thread(target=self._read_keys, name="keyboard-teacher", daemon=True)
        self._reader.start()
        _ACTIVE.append(self)

    def _cbreak(self) -> None:
        isatty = getattr(self._in, "isatty", None)
        if not (isatty and isatty()):
            return
        try:
            import termios
            import tty
        except ImportError:  # pragma: no cover - Windows: keys need Enter there
            from tasks.hardware.errors import platform_error

            raise platform_error("the keyboard teacher's single-key reading", "termios and tty (Unix)") from None

        fd = self._in.fileno()
        saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._restore = lambda: termios.tcsetattr(fd, termios.TCSADRAIN, saved)

    def _read1(self) -> str:
        try:
            return self._in.read(1)
        except (OSError, ValueError):
            return ""

    def _skip_escape(self) -> str:
        """Read the rest of an escape sequence whose ESC was just read: CSI (ESC [ ... final byte, the arrow keys),
        SS3 (ESC O x, arrows and F1-F4 in keypad mode), or ESC x (Alt+x). Its characters are no keys: the A of an
        up arrow would otherwise be taken for a letter. "" at end of input. A lone Escape takes the next key with it."""
        key = self._read1()
        if key == "[":
            while (key := self._read1()) and not "@" <= key <= "~":  # parameter and intermediate bytes
                pass
        elif key == "O":
            key = self._read1()
        return key

    def _read_keys(self) -> None:
        while True:
            key = self._read1()
            if key == ESC:
                if self._skip_escape():
                    continue  # read whole: no key
                key = ""  # end of input inside it
            if not key:
                self._keys.put(_EOF)
                return
            if self._closed.is_set():  # a key typed after the teacher closed: not an action, and no emergency stop
                return
            if self._line_mode.is_set():
                self._keys.put(key)  # typing a line for the console: a space is a space (Ctrl-C stops there)
            elif key == STOP_KEY:
                # Whether a prompt was waiting is read at the key press: once the handler has aborted an action, the
                # controller may already be at its next prompt, which this STOP must not reach.
                waiting = self._waiting.is_set()
                self.emergencies += 1
                self._on_emergency()  # from this thread: STOP must not wait for the controller
                if waiting:  # during an action the aborted step is the whole effect
                    self._keys.put(STOP_KEY)
            elif key not in _IGNORED:
                self._keys.put(key)  # as typed: no letter of any other key's sequence becomes a command

    def reset(self) -> None:
        """A new episode: on a terminal, drop keys typed ahead during the last one (a script's keys are all kept)."""
        if self._restore is None:
            return
        with contextlib.suppress(queue.Empty):
            while True:
                key = self._keys.get_nowait()
                if key is _EOF:
                    self._keys.put(_EOF)
                    break

    def __call__(self, state: Any = None) -> int:
        self._waiting.set()
        try:
            return self._next_action()
        finally:
            self._waiting.clear()

    def _next_action(self) -> int:
        if self._prompt:
            self._out.write("action? w forward, s backward, d right, a left, space STOP, q quit: ")
            self._out.flush()
        while True:
            key = self._keys.get()
            if key is _EOF:
                self._keys.put(_EOF)
                raise OperatorQuit("keyboard teacher: end of input")
            if key == QUIT_KEY:
                raise OperatorQuit("keyboard teacher: quit key")
            if key == STOP_KEY:
                raise EmergencyStop("keyboard teacher: emergency stop key")
            if key in KEYS:
                if self._prompt:
                    self._out.write(f"{ACTIONS[KEYS[key]]}\n")
                return KEYS[key]
            if self._prompt:
                hint = " (caps lock?)" if isinstance(key, str) and key.lower() in (*KEYS, QUIT_KEY) else ""
                self._out.write(f"\n  unknown key {key!r}{hint}; ")

    def read_line(self, echo: TextIO | None = None) -> str:
        """One line typed on this teacher's stream (for the operator console); "" at end of input.

        In cbreak mode the terminal does not echo, so the characters are echoed to `echo`; backspace edits.
        """
        with self.line_mode():
            return self._read_line(echo)

    @contextlib.contextmanager
    def line_mode(self) -> Iterator[None]:
        """While inside, keys are text for the console (no emergency stop on space); nests."""
        with self._line_lock:
            self._line_depth += 1
            self._line_mode.set()
        try:
            yield
        finally:
            with self._line_lock:
                self._line_depth -= 1
                if self._line_depth == 0:
                    self._line_mode.clear()

    def _read_line(self, echo: TextIO | None) -> str:
        show = echo if echo is not None and self._restore is not None else None  # cbreak: the terminal echoes not
        chars: list[str] = []
        while True:
            key = self._keys.get()
            if key is _EOF:
                self._keys.put(_EOF)
                return "".join(chars)
            if key in ("\n", "\r"):
                if show is not None:
                    show.write("\n")
                return "".join(chars) + "\n"
            if key in ("\x7f", "\b"):
                if chars:
                    chars.pop()
                    if show is not None:
                        show.write("\b \b")
                continue
            chars.append(str(key))
            if show is not None:
                show.write(str(key))
                show.flush()

    def close(self) -> None:
        """Give the terminal back its normal mode; keys typed from now on are left alone."""
        self._closed.set()
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        if self._restore is not None:
            self._restore()
            self._restore = None

    def __enter__(self) -> KeyboardTeacher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
