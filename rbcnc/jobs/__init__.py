"""Jobs: what each command does, apart from how it is asked for (cli/, console/) and shown (report/).

Runs on the simulated machine and on the drives, capability, run records, curve tools and listings.
"""
