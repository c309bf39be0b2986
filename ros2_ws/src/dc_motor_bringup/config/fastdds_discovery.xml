<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile the bring-up (dc_motor_bringup.bringup) uses for itself and its nodes when no
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE is set and the RMW is
  rmw_fastrtps_cpp. It only makes each participant announce itself 30 times every 0.1 s at
  start instead of Fast DDS's 5 times. With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and four
  participants starting at once, one of them often misses another's few initial
  announcements and finds it only at the next periodic announcement, 3 s later, so that the
  run reaches sample 0 after about 3 s more. Thirty announcements over 3 s leave no such gap:
  a participant that misses some meets the next 0.1 s later.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="dc_motor_sim_bringup" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
