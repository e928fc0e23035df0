"""The command line: one module per command group, each thin (arguments in, a job called, a report out).

main.py holds the `rbcnc` group; it imports a group's module only when that group is asked for.
"""
