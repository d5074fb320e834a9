"""``python -m vfix``: the ``vfix`` command (:func:`vfix.cli.main`)."""

import sys

from vfix.cli import main

if __name__ == "__main__":  # a tool that imports every module must not run the command
    sys.exit(main())
