"""Acquisition: the DSP frame codec, the serial source, the cycle ring buffer, the link monitor.

Pure parts (``frame``, ``ring_buffer``, ``link_monitor``) have no I/O and are re-exported here;
``sonard.acquisition.serial_source`` wires the decoder to a serial port with reconnect
(docs/acquisition.md).
"""

from sonard.acquisition.frame import (
    DecoderCounters,
    FrameDecoder,
    crc16_ccitt_false,
    encode_frame,
    encode_raw,
)
from sonard.acquisition.link_monitor import LinkMonitor, LinkStats
from sonard.acquisition.ring_buffer import RingBuffer

__all__ = [
    "DecoderCounters",
    "FrameDecoder",
    "LinkMonitor",
    "LinkStats",
    "RingBuffer",
    "crc16_ccitt_false",
    "encode_frame",
    "encode_raw",
]
