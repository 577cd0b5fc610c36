"""Pure analysis of runs: peak measures, summaries, spectra (no ROS import)."""
