"""The calibration commands: ``cachecons calibrate``, ``synth-grid`` and ``sim-calibrate``.

:mod:`tools.calibration.calibrate` fits a calibration from clicks or a grid
image, :mod:`tools.calibration.synth` renders a synthetic grid view with its
clicks, and :mod:`tools.calibration.sim_calibrate` calibrates the simulated
camera; :mod:`tools.calibration.overlay` draws a calibration on its image.
"""
