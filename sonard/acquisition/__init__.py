"""Acquisition: the DSP frame codec, the serial source, the cycle ring buffer, the link monitor.

Pure parts (``frame``, ``ring_buffer``, ``link_monitor``) have no I/O; ``serial_source`` wires
the decoder to a serial port with reconnect.
"""
