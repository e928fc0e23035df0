"""Text for people: the nearest known names to a misspelt one, and numbers as a shop writes them.

The bottom of the house with files/: it imports nothing of rbcnc, and every layer's messages use it.
"""
