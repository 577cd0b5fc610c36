# N consecutive plant samples in one message (struct of arrays), on /psmeid/plant/samples.
# Sample i of the batch is sample first_sample_index + i, stamped header.stamp + i * sample_period_ns.
# Every array holds `count` elements; fields, units and signs as in PlantSample.
uint8 STATE_RUNNING=0
uint8 STATE_FINISHED=1
uint8 STATE_FAULT=2
uint8 STATE_EPISODE=3            # first sample of a new episode (episodes > 1): the plant was reset, the trigger re-arms
std_msgs/Header header          # stamp = sim time of the first sample = first_sample_index * sample_period_ns
uint64 first_sample_index       # k of the first sample of the batch
uint64 sample_period_ns         # ns of sim time between two samples
uint32 count                    # N, samples in this batch (>= 1)
float64[] tip_displacement      # m, hull displacement at the free tip x = L, +up
float64[] tip_velocity          # m/s
float64[] tip_acceleration      # m/s^2
float64[] wave_force            # N, wave contact compression on the hull (= -f_w of Eq. 5)
float64[] damper_force          # N, damper contact compression (= -f_d of Eq. 6)
float64[] spring_force          # N, pre-straining spring force f_ps of Eq. 8
float64[] damper_velocity       # m/s, velocity of the damper mass m_d, +up
float64[] local_error           # m, DP5 embedded local-error estimate (max over the sample's steps)
bool[] switch_released          # false while the switch holds the cocked spring
uint8[] plant_state             # STATE_* above; STATE_FINISHED on the last sample of a run
