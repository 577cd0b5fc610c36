# Table 1 of Son et al. (2020), "A Novel Boat Shock Vibration Control using Momentum
# Exchange Principle with Pre-Straining Spring Mechanism", with the corrections of
# docs/physics.md. ROS 2 parameter-file format: '/**' reaches every node, the named
# sections only that node. SI units; positions in metres from the hinge.

# Node options: each node also reads its own section (rcl's matching: 'psmeid_plant',
# '/psmeid_plant' and '/**/psmeid_plant' all reach the plant, in any namespace for the last).
# The values here are the defaults. They come BEFORE '/**' on purpose: rcl applies the
# sections a node matches in file order, and puts `-p key:=value` into '/**', so a node
# section after '/**' would beat `-p` (psmeid run refuses a --set that would not reach).
/**/psmeid_plant:
  ros__parameters:
    mode: lockstep           # lockstep (deterministic, equals the offline run) | paced
    real_time_factor: 1.0    # paced: sim s per wall s
    pacing: causal           # paced: causal (never past the trigger's answers) | free (never waits)
    status_timeout: 2.0      # s (wall), lockstep: longest wait for a sample's trigger status
    end_linger: 0.2          # s (wall), time up after the last sample
    wait_for_peers: 2        # subscriptions of the sample topic before sample 0
    peer_timeout: 30.0       # s (wall)
    clock_every: 10          # /clock with every 10th sample (and the last)
    backlog_max: 16384       # one process: messages the logger may hold unrecorded (then lockstep/causal wait, free fails)
    samples_per_message: 0   # N consecutive samples per message (1: PlantSample; >1: PlantSampleBatch; 0: auto, 25 paced in one process, else 1)
    actuation: at_due        # at_due: a release applied at its commanded sample | on_arrival
    episodes: 1              # paced: slams back to back in one suite (the plant resets, the trigger re-arms)
    cpu_affinity: -1         # CPU to pin the node's threads to (-1: none)
    thread_priority: 0       # SCHED_FIFO priority 1-99 (0: the normal scheduler)
    lock_memory: false       # mlockall against page faults
/**/psmeid_trigger:
  ros__parameters:
    detector_signal: wave_force  # wave_force (N) | tip_acceleration (m/s^2)
    threshold: 2.0           # in the signal's unit
    debounce: 2              # samples above the threshold
    delay_samples: -1        # -1: round(release_delay_factor T_w / sample period)
    max_gap: 2               # missing samples tolerated
    stuck_samples: 0         # frozen-input FAULT after this many samples (0: off)
    wait_for_peers: 2
    idle_timeout: 5.0        # s (wall), 0: never
    backend: python          # python | c99 (the C core through ctypes) | firmware (the Cortex-M board under QEMU in the loop)
    firmware_board: mps2-an386  # firmware backend: mps2-an386 (Cortex-M4F) | mps2-an385 (M3)
    send_release: at_detection  # at_detection: the command names its due sample | when_due
    cpu_affinity: -1         # CPU to pin the node's threads to (-1: none)
    thread_priority: 0       # SCHED_FIFO priority 1-99 (0: the normal scheduler)
    lock_memory: false       # mlockall against page faults
/**/psmeid_logger:
  ros__parameters:
    chunk_size: 65536        # bytes per MCAP chunk (bag_path comes from `psmeid run --out`)
    overwrite: false
    idle_timeout: 5.0        # s (wall), 0: never
    unbatch: true            # also write batches' samples one by one on /psmeid/logger/sample
    bag_writer: auto         # auto: a child process writes the bag when the nodes share one | node | process
    cpu_affinity: -1         # CPU to pin the node's threads to (-1: none)
    thread_priority: 0       # SCHED_FIFO priority 1-99 (0: the normal scheduler)
    lock_memory: false       # mlockall against page faults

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
    n_modes: 5               # rigid + 4 elastic, as in the paper
    n_elements: 20           # Hermite-cubic elements
    x_w: 0.3                 # m, wave contact point (centre)
    x_d: 0.3                 # m, damper position (centre)
    wave_gap: 0.0            # m, initial hull-wave gap (0: contact at t = 0; large: no slam)
    release_delay_factor: 0.1  # release 0.1 T_w after contact onset
    dt: 1.0e-6               # s, fixed DP5 step
    t_end: 0.01              # s
    sample_rate: 100000.0    # Hz, sensor/output rate
    peak_window: [0.0, 0.01] # s
    sensor_filter_order: 0   # no anti-alias chain: the paper's ideal sampling (docs/physics.md)
    acc_bandwidth_hz: 1000.0 # Hz, accelerometer chain: 4th-order Butterworth corner (docs/physics.md)
    locate_contacts: true    # cut DP5 steps at located contact changes; false: the plain fixed step (docs/performance.md)
    damper: psmeid           # none | pmeid | psmeid
    damper_gravity: false    # gravity on m_c, m_d too (paper: hull only)
