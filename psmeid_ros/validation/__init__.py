"""Validation of the modal model against an independent full finite-element model (OpenSees).

Pure (no ROS import). Needs ``openseespy`` (the ``dev`` extra); :mod:`.fem` says so in one
line when it is missing.
"""
