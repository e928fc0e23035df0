# Use from another repository's .pre-commit-config.yaml:
#   - repo: <this repository>
#     rev: <tag>
#     hooks:
#       - id: rbcnc-check
- id: rbcnc-check
  name: rbcnc check
  description: Check .rbp part programs for four-roll CNC bending machines.
  entry: rbcnc check
  language: python
  files: \.rbp$
  types: [file]
- id: rbcnc-fmt
  name: rbcnc fmt
  description: keep .rbp part programs in rbcnc's canonical layout (fails and lists the files that would change)
  entry: rbcnc fmt --check
  language: python
  files: \.rbp$
