"""What the process itself must do for the layers above it (collector.py: the garbage collector held off)."""
