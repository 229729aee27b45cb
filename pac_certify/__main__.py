"""``python -m pac_certify`` is the same as the ``pac-certify`` command."""

from .cli import main

raise SystemExit(main())
