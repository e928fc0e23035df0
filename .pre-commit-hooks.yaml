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
