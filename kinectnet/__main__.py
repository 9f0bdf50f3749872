"""``python -m kinectnet``: the command line (see :mod:`kinectnet.cli`)."""
import sys

from kinectnet.cli import main

# guarded: the layout search's Dask workers are spawned processes, which import the main module
# again (as ``__mp_main__``) and must not run the command line a second time
if __name__ == "__main__":
    sys.exit(main())
