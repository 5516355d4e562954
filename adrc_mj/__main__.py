"""``python -m adrc_mj``: the command line, as ``adrc-mj``."""
import sys

from adrc_mj.front.cli import main

sys.exit(main())
