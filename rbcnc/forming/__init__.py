"""Forming: the physics of roll bending and its models, pure computation.

Geometry of the loaded bend, sections, materials, springback, the prior, reach, forces, the plant,
the R–d curve's records, models and fits, and the loop at the machine.  It imports only text/ and
files/ (docs/architecture.md): it defines the plain records it needs, and the machine profile
loader builds them.  Curves are kept by store/.
"""
