"""``python -m psrverify`` (see :mod:`psrverify.cli`)."""

import sys

try:
    from psrverify.cli import main
except KeyboardInterrupt:  # Ctrl-C while Python is still importing: the same status as later
    print("psrverify: interrupted", file=sys.stderr)
    sys.exit(130)

__all__: list[str] = []

sys.exit(main())
