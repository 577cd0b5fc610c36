# One plant sample, published at the sensor rate on /psmeid/plant/sample.
# Frames/signs: vertical displacement positive up (REP-103 z up); x along the hull from the hinge.
uint8 STATE_RUNNING=0
uint8 STATE_FINISHED=1
uint8 STATE_FAULT=2
uint8 STATE_EPISODE=3            # first sample of a new episode (episodes > 1): the plant was reset, the trigger re-arms
std_msgs/Header header          # stamp = sim time of the sample = sample_index * sample_period
uint64 sample_index             # k, samples since the start of the run (t = 0 at first contact)
float64 tip_displacement        # m, hull displacement at the free tip x = L, +up
float64 tip_velocity            # m/s
float64 tip_acceleration        # m/s^2
float64 wave_force              # N, wave contact compression on the hull (> 0 pushes the hull up); = -f_w of the paper's Eq. 5
float64 damper_force            # N, damper contact compression (> 0 pushes the hull down); = -f_d of Eq. 6
float64 spring_force            # N, pre-straining spring force f_ps of Eq. 8
float64 damper_velocity         # m/s, velocity of the damper mass m_d, +up
bool switch_released            # false while the switch holds the cocked spring
float64 local_error             # m, DP5 embedded local-error estimate (max over the sample's integration steps)
uint8 plant_state               # STATE_* above; STATE_FINISHED on the last sample of a run
