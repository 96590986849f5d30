"""`python -m avisd` is the `avisd` command."""

import sys

from avisd.cli import main

sys.exit(main())
