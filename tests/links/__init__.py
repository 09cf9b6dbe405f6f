"""Vehicle link tests: codecs, transports on loopback, the same body over MAVLink, CAN and sil:."""
