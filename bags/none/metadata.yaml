rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 10000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 2082
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: best_effort
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 79
  - topic_metadata:
      name: /psmeid/plant/sample
      type: psmeid_msgs/msg/PlantSample
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_b67fe216693b903f78f66f394b74c16bddcda998929397ac51da2e0f5dcae100
    message_count: 1001
  - topic_metadata:
      name: /psmeid/trigger/status
      type: psmeid_msgs/msg/TriggerStatus
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_566b2d10e8ad55bafd3673d3a6b3000a0bbc9c6543b63daf7fcdf5b007d481a1
    message_count: 1001
  - topic_metadata:
      name: /psmeid/trigger/release
      type: psmeid_msgs/msg/ReleaseCommand
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_8bee89f45abcf408fa6ee51b7aee94574512ea230d56a86d5a5d3ce2a85588b0
    message_count: 1
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - none_0.mcap
  files:
  - path: none_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 10000000
    message_count: 2082
  custom_data:
    psmeid.params: '{"E": 120000000000.0, "F_w": null, "L": 0.6, "c_cd": 80.0, "c_cw":
      0.0, "c_d": 0.0, "c_w": 0.0, "damper": "none", "damper_gravity": false, "damper_mass_ratio":
      0.005, "dt": 1e-06, "g": 9.81, "k_cd": 5000000.0, "k_cw": 500000.0, "k_d": 0.0,
      "k_ps": null, "k_w": 2000.0, "locate_contacts": true, "m_c": 0.00012, "m_w":
      0.1, "n_elements": 20, "n_modes": 5, "omega0": 1.0, "peak_window": [0.0, 0.01],
      "release_delay_factor": 0.1, "rho": 8400.0, "sample_rate": 100000.0, "sensor_noise_acc":
      0.0, "sensor_noise_force": 0.0, "sensor_seed": 0, "t_end": 0.01, "thickness":
      0.008, "wave_gap": 0.0, "width": 0.06, "x_d": 0.3, "x_ps": null, "x_w": 0.3,
      "zeta": 0.0}'
  ros_distro: kilted
