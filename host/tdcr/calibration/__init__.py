"""Calibration from recorded data: fit a robot's real geometry, tendon offsets, stretch and the tracker's frame.

data: load recordings (the ftdcr format, or a tdcr recording joined with a tracker export);
model: the calibrated robot as a parameter vector, and the tip it predicts; fit: robust bounded
least squares, cross-validation by motion, the model choice; report: tables, JSON, plots;
store: the [calibration] table written into a robot file (docs/robot.md).
"""
