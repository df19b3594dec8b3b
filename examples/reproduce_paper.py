"""Reproduce the paper's scaling study (Secs. IV.B-C): every sweep, both amplitude
modes, fits with 95 % intervals, Figs. 7-11 and a report beside the paper's numbers.

    python examples/reproduce_paper.py [--out docs/results/paper_study] [--dask local|ADDRESS]
    python examples/reproduce_paper.py --mini --out mini_study    # the CI-size miniature

The same as ``ase-sheet study paper`` (``ase-sheet study mini`` with ``--mini``); other
options pass through.  Results go to an ase.db (``OUT/study.db``, one row per relaxed
state; ``ase db OUT/study.db`` lists them); running it again skips the stored points,
so an interrupted run resumes.  Measured: 5.3-6.7 minutes on 2 cores (seven runs)
(docs/results/paper_study.md).
"""

from __future__ import annotations

import sys

from ase_sheet.cli import main as cli


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    name = "paper"
    if "--mini" in args:
        args.remove("--mini")
        name = "mini"
    if "--out" not in args:
        args = ["--out", f"{name}_study", *args]
    return cli(["study", name, *args])


if __name__ == "__main__":
    sys.exit(main())
