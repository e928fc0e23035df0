"""The interpreter: what a program means.

Parameters, expressions, O-word control flow, modal state and cycles, turned
into the canon (``rbcnc.canon``) and semantic diagnostics.
"""
