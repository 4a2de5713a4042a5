"""Screening people for visual markers of air-borne disease (paper: "Using SeekNet for
Environmental Marker Monitoring", Table II).

- :mod:`~seeknet_core.screening.observation`: one screener's view quality and noisy scores.
- :mod:`~seeknet_core.screening.fusion`: late fusion, screening confidence and Acc_C19.
- :mod:`~seeknet_core.screening.ensemble`: the default ensemble and the per-person state.
"""
