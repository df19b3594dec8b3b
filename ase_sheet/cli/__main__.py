"""``python -m ase_sheet.cli``: runs the command line only when run as a program, so
importing this module (as a crafted file might ask) does nothing."""

from . import main

if __name__ == "__main__":
    raise SystemExit(main())
