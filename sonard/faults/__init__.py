"""Sensor fault detection and assessment (dissertation chapter 7)."""
