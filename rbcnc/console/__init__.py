"""The operator console (``rbcnc serve``): a web page at the machine, on Starlette."""
