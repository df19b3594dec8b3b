"""The crescent's paper study (Secs. IV.B-C) as data, its fits and its report: a study
of one scene in the studies layer (the generic modules beside it import nothing of it).

``ase-sheet study paper | mini | graded_large`` (entry points of group
``ase_sheet.studies``) run :func:`.study.paper_study` and its smaller kin.
"""
