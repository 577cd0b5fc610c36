# Release command sent by the trigger on /psmeid/trigger/release.
std_msgs/Header header          # stamp = sim time of the sample at which the command was sent
uint64 answers_sample           # the due sample: the switch opens for the step leaving it (detection_sample + delay_samples when sent at detection)
uint64 detection_sample         # sample index at which the slam was detected
builtin_interfaces/Time detection_stamp  # sim time of detection
uint32 delay_samples            # whole samples counted from detection to release (round(0.1 T_w / sample period))
float64 delay                   # s, delay_samples * sample period
