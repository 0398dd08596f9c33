<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS transports for 640x480 RGB-D at 30 Hz on one machine (ocular_skill/README.md, "Running on a robot").
  Fast DDS' default shared-memory segment (about 0.5 MB) cannot hold a 0.9 MB rgb8 image, which then goes over
  fragmented UDP and is lost, reliable or not; a 16 MB segment carries every frame. It matters on the PUBLISHER
  side (the camera driver, `ocular play`): export FASTRTPS_DEFAULT_PROFILES_FILE=<this file> before starting it
  (and the node, for its debug image). UDPv4 with 4 MB socket buffers stays available for other machines.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ocular_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>ocular_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ocular_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ocular_shm</transport_id>
        <transport_id>ocular_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
