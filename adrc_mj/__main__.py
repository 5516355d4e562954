"""``python -m adrc_mj``: the command line, as ``adrc-mj``."""
from adrc_mj.front.cli import run

run()
