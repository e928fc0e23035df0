"""The drive link: CiA 402 drives over Modbus TCP (docs/drive-link.md).

``cia402`` holds the device profile's words and states, ``registers`` the
register map and word encoding taken from the machine profile, ``client`` the
executor that streams the canon to the drives, ``drivesim`` a simulated rack
of drives behind the same map.  pymodbus is imported only here.
"""
