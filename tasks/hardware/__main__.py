"""`python -m tasks.hardware ...` is `python -m tasks.hardware.cli ...`."""

from tasks.hardware.cli import main

raise SystemExit(main(prog="python -m tasks.hardware"))
