"""The DSP board emulator: simulated cycles as serial frames on a pty or serial device."""

from sonard.emulator.board import BoardEmulator, EmulatedCycle
from sonard.emulator.stream import StreamStats, open_pty, stream

__all__ = ["BoardEmulator", "EmulatedCycle", "StreamStats", "open_pty", "stream"]
