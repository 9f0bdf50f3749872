"""``python -m kinectnet``: the command line (see :mod:`kinectnet.cli`)."""
import sys

from kinectnet.cli import main

sys.exit(main())
