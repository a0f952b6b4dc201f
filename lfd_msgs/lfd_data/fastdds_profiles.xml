<?xml version="1.0" encoding="UTF-8"?>
<!-- lfd's Fast DDS profiles (lfd_data/dds.py points FASTRTPS_DEFAULT_PROFILES_FILE here unless
     you set your own file).

     "service": rmw_fastrtps_cpp loads the data_writer profile named "service" for every service
     server's response writer (and so for every action server's goal, cancel and result services).
     Before it sends a response, rmw_send_response waits up to that writer's
     reliability.max_blocking_time for the writer to match the client's response reader; when it
     has not matched by then, the response is dropped ("failed to send response (timeout)") and
     the client waits for good. Fast DDS' default is 100 ms, which a client made just before its
     first call can miss on a loaded machine; 5 s covers discovery there. The wait is only taken
     while that client's reader is not matched yet; a client that is gone is not waited for. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <max_blocking_time>
            <sec>5</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
