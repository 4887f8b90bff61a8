"""The ``millsim`` command of the installed package (``python -m millsim``, or the console
script ``millsim``): the same command line as the binary of a source build, run in this
interpreter with the package's own files."""

import sys

from . import _native


def main() -> None:
    sys.exit(_native.cli([sys.argv[0], *sys.argv[1:]]))


if __name__ == "__main__":
    main()
