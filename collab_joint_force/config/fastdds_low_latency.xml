<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the collab_joint_force control loop (Fast DDS 2.14, rmw_fastrtps 8.4,
  ROS 2 Jazzy). Enable it for every process of the loop with

    export FASTRTPS_DEFAULT_PROFILES_FILE=<prefix>/share/collab_joint_force/config/fastdds_low_latency.xml

  (FASTDDS_DEFAULT_PROFILES_FILE is the Fast DDS 3 name of the same variable; set both when
  unsure). `python -m collab_joint_force.bench` measures the loop with and without it in the
  same run (README, Real-time performance).

  What rmw_fastrtps does with such a file, and so what belongs here: it starts from the default
  participant, writer and reader profiles below, then applies the ROS QoS of each publisher and
  subscription (reliability, history kind and depth, durability: collab_joint_force/qos.py is
  the one place those are chosen, so they are not repeated here), its own publication mode
  (RMW_FASTRTPS_PUBLICATION_MODE, default SYNCHRONOUS; the XML's only with AUTO) and, under
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, its own transports (shared memory + UDPv4). The
  settings below are the ones left to this file.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <library_settings>
    <!-- FULL (the Fast DDS default, pinned here so no other profile turns it off): a writer and
         a reader in the same process (the composed `stack`) exchange samples inside the
         publish call, with no transport and no reception thread in between. That is what
         makes one process cheaper than three on two cores. -->
    <intraprocess_delivery>FULL</intraprocess_delivery>
  </library_settings>

  <profiles>
    <transport_descriptors>
      <!-- Same host: shared memory carries the samples, one copy and no kernel socket. A
           joint state or a command is ~100 bytes, so the default 512 KiB segment holds
           thousands; the port queue is cut from 512 to 64 descriptors so that a reader which
           fell behind does not wake up to hundreds of stale samples to run through (the
           readers keep only the newest). -->
      <transport_descriptor>
        <transport_id>cjf_shm</transport_id>
        <type>SHM</type>
        <port_queue_capacity>64</port_queue_capacity>
      </transport_descriptor>
      <!-- UDPv4 stays for discovery and for tools on other hosts (ros2 topic echo over the
           network); on one host the data goes over shared memory. -->
      <transport_descriptor>
        <transport_id>cjf_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="cjf_low_latency_participant" is_default_profile="true">
      <rtps>
        <!-- Replaced by rmw under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the package's
             tests and benchmark); used with SUBNET, a robot's usual setting. -->
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>cjf_shm</transport_id>
          <transport_id>cjf_udp</transport_id>
        </userTransports>
      </rtps>
    </participant>

    <data_writer profile_name="cjf_low_latency_writer" is_default_profile="true">
      <qos>
        <!-- The sample is handed to the transport in the caller's thread: no hand-over to an
             asynchronous sender thread, which on two cores costs a context switch per
             message (used by rmw only with RMW_FASTRTPS_PUBLICATION_MODE=AUTO; its own
             default is the same). -->
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
      </qos>
      <!-- Samples are preallocated at their first size and grown only if a larger one comes:
           no allocation per publish for messages whose size never changes (a joint state of
           a fixed set of joints, a command of a fixed length). -->
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="cjf_low_latency_reader" is_default_profile="true">
      <!-- As for the writer: no allocation per received sample. -->
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
