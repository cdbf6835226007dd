"""``python -m spdnn_compiler`` is ``spdnnc``: ``torchrun -m spdnn_compiler train ...`` works.

:func:`run` is the installed ``spdnnc`` too: a Ctrl-C while the command line loads, before any
command runs, ends with one line and status 130 (as a Ctrl-C during ``train`` or ``experiment
run`` does), not with Python's KeyboardInterrupt traceback.
"""

import sys


def run() -> None:
    """The ``spdnnc`` command."""
    try:
        from .cli import main  # late: a Ctrl-C during this import is caught here
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted\n")
        raise SystemExit(130) from None
    main(prog_name="spdnnc")


if __name__ == "__main__":
    run()
