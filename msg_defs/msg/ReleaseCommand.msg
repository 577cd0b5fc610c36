# Release command sent by the trigger on /psmeid/trigger/release.
std_msgs/Header header          # stamp = sim time at which the command is issued
uint64 answers_sample           # plant sample index this command answers; the plant releases from the next sample on
uint64 detection_sample         # sample index at which the slam was detected
builtin_interfaces/Time detection_stamp  # sim time of detection
uint32 delay_samples            # whole samples counted from detection to release (round(0.1 T_w / sample period))
float64 delay                   # s, delay_samples * sample period
