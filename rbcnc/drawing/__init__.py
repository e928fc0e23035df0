"""Drawings: a part's centre line from DXF (ezdxf), the program it needs, the bent part against it."""
