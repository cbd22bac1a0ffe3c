"""``python -m psrverify`` (see :mod:`psrverify.cli`)."""

import sys

__all__: list[str] = []

try:
    from psrverify.cli import run
except KeyboardInterrupt:  # Ctrl-C while Python is still importing: the same status as later
    print("psrverify: interrupted", file=sys.stderr)
    sys.exit(130)

if __name__ == "__main__":  # importing this module (doctest collection) must not run the CLI
    run()
