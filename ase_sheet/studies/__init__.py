"""Parameter sweeps with continuation, a resumable ase.db store, and log-log fits
(paper Secs. IV.B-C).  Building blocks of ``ase-sheet study``."""
