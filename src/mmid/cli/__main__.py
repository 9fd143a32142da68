"""``python -m mmid.cli``: the same as the ``mmid`` command."""

import sys

from mmid.cli import main

sys.exit(main())
