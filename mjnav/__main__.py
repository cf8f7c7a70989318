"""``python -m mjnav``: the same as the ``mjnav`` command."""

from mjnav.cli import entry

entry()
