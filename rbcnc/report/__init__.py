"""Renderings: a check's diagnostics as text, JSON, JUnit and GitHub annotations; figures and SVG charts.

It renders what the layers below it computed and computes nothing of its own.
"""
