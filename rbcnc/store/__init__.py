"""Curve stores behind one interface (curves.py): curve files in a folder, or a PostgreSQL database.

document.py holds the curve document both share: its format, how it is validated and written.
"""
