"""Forming: pure computation of roll bending, plus the curve store.

Geometry of the loaded bend, sections, materials, springback, the R–d models
and curve files.  It imports nothing from lang, interp or machine: it defines
the plain records it needs, and the machine profile loader builds them.
"""
