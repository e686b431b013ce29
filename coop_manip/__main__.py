"""``python -m coop_manip``: the ``coop-manip`` command line (see ``coop_manip.cli.main``)."""

import sys

from coop_manip._start import main

if __name__ == "__main__":
    sys.exit(main())
