"""``python -m psrverify`` (see :mod:`psrverify.cli`)."""

import sys

from psrverify.cli import main

sys.exit(main())
