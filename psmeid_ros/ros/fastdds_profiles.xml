<?xml version="1.0" encoding="UTF-8" ?>
<!--
  psmeid_ros's Fast DDS profile (loaded through FASTDDS_DEFAULT_PROFILES_FILE unless that is
  set already; see psmeid_ros/ros/fastdds.py).

  The builtin transports (shared memory + UDPv4) with a larger shared-memory transport:
  - segment_size: the pool a participant sends from (default 512 KiB). At 50,000 samples/s
    the default pool ran out while readers still held buffers, and a sample that finds no
    buffer is not sent; the reliable protocol's repairs then cost more than the data.
  - port_queue_capacity: messages a participant's receive port holds (default 512). A
    full port drops what arrives, with the same effect.
  With the defaults a 50,000 msg/s flood lost 40 % of the samples to the logger; with
  these sizes nothing (docs/performance.md).

  Writers: heartbeat_period 20 ms (default 3 s). A reliable reader acknowledges what it
  has only when a heartbeat asks, so with the default a writer learnt that its readers had
  a sample up to 3 s later: wait_for_all_acked could not tell within a run's start or end
  whether the readers were there (it always ran to its bound), and a lost sample waited as
  long for its repair. With 20 ms an acknowledgement takes about 25 ms here.

  Readers: max_samples 16,384 (default 5,000), the most a reader's keep-last queue can hold
  whatever depth it asks for: the logger asks for 16,384 (psmeid_ros/interfaces/topics.py).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>psmeid_shm</transport_id>
        <type>SHM</type>
        <segment_size>4194304</segment_size>
        <port_queue_capacity>16384</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>psmeid_udpv4</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="psmeid_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>psmeid_shm</transport_id>
          <transport_id>psmeid_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="psmeid_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>20000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
    <data_reader profile_name="psmeid_reader" is_default_profile="true">
      <topic>
        <resourceLimitsQos>
          <max_samples>16384</max_samples>
          <max_samples_per_instance>16384</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
    </data_reader>
  </profiles>
</dds>
