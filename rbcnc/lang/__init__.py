"""The .rbp language front end: text in, blocks of AST and syntax diagnostics out.

It knows text and nothing else (see docs/architecture.md).
"""
