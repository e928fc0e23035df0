"""The machine: profiles (geometry, limits, interlocks, register map) and the
executors of the canon.

``rbcnc.machine.profile`` is data that both the interpreter and the executors
read, so it sits below the interpreter; the executors consume only the canon.
"""

DEFAULT_MACHINE = "jing2023"  # the built-in profile a program without MACHINE runs on
