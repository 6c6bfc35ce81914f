<?xml version="1.0" encoding="UTF-8"?>
<!-- shimmy_ros: the Fast DDS participants of the rig's processes announce themselves every
     0.5 s instead of every 3 s (Fast DDS's default); everything else is Fast DDS's and ROS's
     own defaults. Why: shimmy_ros/nodes/discovery.py. Your own profiles file
     (FASTRTPS_DEFAULT_PROFILES_FILE) is used instead of this one where you set it. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="shimmy_ros" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
