"""The field's four corners clicked in a window, for `calibrate-field --corners click` (no corner markers printed).

    python -m tasks.hardware calibrate-field --camera 0 --out field.json --corners click --camera-at X,Y,Z

The overhead frame is shown in a matplotlib window (the project's OpenCV is the headless build, which has no windows).
The title names the corner to click next, in the corner markers' order: 1 at (-L/2, +W/2), 2 (+L/2, +W/2),
3 (+L/2, -W/2), 4 (-L/2, -W/2), +x towards the goal the robot attacks. Zoom with the toolbar for a precise click (a
click while a toolbar mode is on only zooms or pans); Backspace takes the last click back; the fourth click closes the
window. Closing it earlier, or Escape, stops the calibration and writes nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tasks.hardware.errors import ConfigError, OperatorAbort
from tasks.hardware.markers import CORNER_NAMES  # the corners, in the markers' order

NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}  # matplotlib's file-only backends


class CornerClicker:
    """The four corners' pixel positions, clicked on `frame` (BGR). `figure` is matplotlib's (tests pass events to
    its canvas); `run()` shows it and waits."""

    def __init__(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        self.points: list[tuple[float, float]] = []
        self.aborted = False
        self.figure, self.axes = plt.subplots(figsize=(10, 10 * frame.shape[0] / frame.shape[1]))
        self.axes.imshow(frame[..., ::-1])  # BGR -> RGB
        self.axes.set_axis_off()
        self._marks = self.axes.plot([], [], "o-", color="lime", markersize=8, markerfacecolor="none")[0]
        self.figure.canvas.mpl_connect("button_press_event", self._click)
        self.figure.canvas.mpl_connect("key_press_event", self._key)
        self._title()

    @property
    def done(self) -> bool:
        return len(self.points) == len(CORNER_NAMES)

    def _title(self) -> None:
        if self.done:
            text = "four corners clicked"
        else:
            text = f"click corner {CORNER_NAMES[len(self.points)]}   (Backspace: undo, Esc: stop)"
        self.axes.set_title(text)
        xs, ys = zip(*self.points, strict=True) if self.points else ((), ())
        self._marks.set_data(list(xs), list(ys))
        self.figure.canvas.draw_idle()

    def _click(self, event: Any) -> None:
        toolbar = getattr(self.figure.canvas, "toolbar", None)
        if event.inaxes is not self.axes or event.button != 1 or self.done or (toolbar is not None and toolbar.mode):
            return
        self.points.append((float(event.xdata), float(event.ydata)))
        self._title()
        if self.done:
            self._close()

    def _key(self, event: Any) -> None:
        if event.key == "backspace" and self.points:
            self.points.pop()
            self._title()
        elif event.key == "escape":
            self.aborted = True
            self._close()

    def _close(self) -> None:
        import matplotlib.pyplot as plt

        plt.close(self.figure)

    def run(self) -> list[tuple[float, float]]:
        """Show the window until four corners are clicked; OperatorAbort if it is closed first."""
        import matplotlib
        import matplotlib.pyplot as plt

        backend = matplotlib.get_backend()
        if not (self.done or self.aborted):
            if backend.lower() in NON_INTERACTIVE:  # matplotlib falls back to these where no window can open
                self._close()
                raise ConfigError(f"--corners click: no window can open here (matplotlib's backend is {backend!r}: "
                                  "no display); give the corners by pixel, --corners 'u,v u,v u,v u,v', read off a "
                                  "snapshot (--camera snapshot.png)")
            plt.show(block=True)
        if self.aborted or not self.done:
            raise OperatorAbort(f"--corners click: stopped after {len(self.points)} of 4 corners; nothing written")
        return list(self.points)
