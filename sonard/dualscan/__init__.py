"""The second source system: a dual ultrasonic scanner with a camera (Song & Tang 1996).

Two parallel Polaroid transducers 0.30 m apart and a CCD camera on a platform turned in 1.8°
steps through 360°; raw-data constraints, fused distance, an EDKF per wall, frame change,
``similar`` and Kalman ``merge`` (docs/song-tang.md).
"""
