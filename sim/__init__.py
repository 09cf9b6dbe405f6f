"""The SIL plant: MULLAYA 6-DOF dynamics, actuators, sensors, faults and the vehicle side of the links.

May import :mod:`firmware_iface`, never :mod:`hil`.
"""
