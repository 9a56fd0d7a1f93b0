"""Landmark bookkeeping shared by the coupled SLAM (:mod:`sonard.localization.slam`) and the
global map (:mod:`sonard.mapping`), below both: map targets (``types``), world-frame segments
with Song & Tang's similarity and Kalman merge and their extents (``segments``), robot → world
transforms (``transform``), corner phantoms (``corners``), and the coupled SLAM's landmark
records, stored map and vectorised neighbour tests (``bookkeeping``).
"""
