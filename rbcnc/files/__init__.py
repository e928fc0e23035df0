"""Files: writing them atomically, reading YAML within bounds, the user's private cache.

The bottom of the house: it imports nothing of rbcnc (docs/architecture.md).
"""
