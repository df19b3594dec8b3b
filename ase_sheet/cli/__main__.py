"""``python -m ase_sheet.cli``."""

from . import main

raise SystemExit(main())
