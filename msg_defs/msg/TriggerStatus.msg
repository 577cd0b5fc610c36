# Trigger state, one per plant sample, on /psmeid/trigger/status.
uint8 STATE_ARMED=0
uint8 STATE_DETECTED=1
uint8 STATE_RELEASED=2
uint8 STATE_FAULT=3
uint32 FAULT_NONE=0
uint32 FAULT_NAN=1              # a non-finite sample value
uint32 FAULT_MISSING=2          # a gap in sample indices
uint32 FAULT_CLOCK_BACKWARDS=4  # sample index or stamp went backwards / repeated
uint32 FAULT_STUCK=8            # sensor value frozen for too many samples
std_msgs/Header header          # stamp = stamp of the plant sample answered
uint64 sample_index             # plant sample index this status answers
uint8 state                     # STATE_* above
float64 detector_value          # detector input seen for this sample (N or m/s^2, per detector_signal)
uint32 debounce_count           # consecutive samples above threshold
uint32 delay_remaining          # samples left before release (while DETECTED)
uint32 faults                   # bitmask of FAULT_* seen so far
uint64 release_free_until       # no release command answers a sample <= this (lockstep lookahead; 2^64-1: none will come)
