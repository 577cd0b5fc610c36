# The converged model: params/paper.yaml (Table 1 of Son et al. 2020) with enough modes
# and elements that every band-limited and shock measure has converged to 2 %
# (`psmeid convergence`; docs/physics.md, "Convergence in the number of modes"): 20 modes
# (highest 14 kHz) on 48 elements, the DP5 step following the highest mode kept. The raw
# peak tip acceleration converges at no resolution (it grows with every mode added): read
# the band-limited columns. ROS 2 parameter-file format, SI units.
/**:
  ros__parameters:
    rho: 8400.0              # kg/m^3, beam density
    E: 120.0e+9              # Pa, elastic modulus
    L: 0.6                   # m, hull (beam) length, hinge to tip
    width: 0.06              # m, b
    thickness: 0.008         # m, h
    damper_mass_ratio: 0.005 # m_d / m_beam (Table 1's 0.012 kg rounds 0.012096 kg)
    m_c: 0.12e-3             # kg, damper contact mass
    m_w: 0.1                 # kg, wave mass
    k_cd: 5.0e+6             # N/m, damper contact stiffness
    c_cd: 80.0               # N s/m, damper contact damping
    k_cw: 5.0e+5             # N/m, wave contact stiffness
    c_cw: 0.0                # N s/m, wave contact damping
    k_w: 2000.0              # N/m, wave stiffness
    c_w: 0.0                 # N s/m (not in Table 1)
    k_d: 0.0                 # N/m (not in Table 1)
    c_d: 0.0                 # N s/m (not in Table 1)
    k_ps: auto               # N/m, Eq. 16: 0.25 m_d omega_w^2 (Table 1's 3e5 contradicts it)
    x_ps: auto               # m, Eq. 19: 0.63 F_w / k_ps
    F_w: auto                # N, v0 sqrt(k_cw m_w); 'measured' = no-damper first-pulse peak
    omega0: 1.0              # rad/s, initial hull rotation toward the wave
    g: 9.81                  # m/s^2
    zeta: 0.0                # modal damping ratio (not given by the paper)
    rayleigh_alpha: 0.0      # 1/s, mass-proportional damping (elastic modes)
    rayleigh_beta: 0.0       # s, stiffness-proportional damping
    n_modes: 20              # rigid + 19 elastic (highest 14.1 kHz): band-limited measures converged
    n_elements: 48           # Hermite-cubic elements (the 20 modes within 0.12 % of 64 elements)
    x_w: 0.3                 # m, wave contact point (centre)
    x_d: 0.3                 # m, damper position (centre)
    wave_gap: 0.0            # m, initial hull-wave gap (0: contact at t = 0; large: no slam)
    release_delay_factor: 0.1  # release 0.1 T_w after contact onset
    dt: auto                 # s, fixed DP5 step: follows the highest mode kept (1 us here)
    t_end: 0.01              # s
    sample_rate: 100000.0    # Hz, sensor/output rate
    peak_window: [0.0, 0.01] # s
    sensor_filter_order: 8   # anti-alias chain before the sampler: 8-pole Butterworth (docs/physics.md)
    sensor_filter_hz: 10000.0  # Hz, its -3 dB corner: a shock accelerometer's usable band
    acc_bandwidth_hz: 1000.0 # Hz, accelerometer chain: 4th-order Butterworth corner (docs/physics.md)
    locate_contacts: true    # cut DP5 steps at located contact changes; false: the plain fixed step (docs/performance.md)
    damper: psmeid           # none | pmeid | psmeid
    damper_gravity: false    # gravity on m_c, m_d too (paper: hull only)
