rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    lfd.demo_id: wb_05
    lfd.initial_arm: '0'
    lfd.is_correction: 'false'
    lfd.object_ids: marker_holder,checkbox_robot,checkbox_male,checkbox_female
    lfd.rate_hz: '10.0'
    lfd.smoothing: savgol
    lfd.start_ns: '62000000000'
    lfd.state: complete
    lfd.task_name: whiteboard
  duration:
    nanoseconds: 11958333334
  files:
  - duration:
      nanoseconds: 11958333334
    message_count: 365
    path: wb_05.mcap
    starting_time:
      nanoseconds_since_epoch: 61983333333
  message_count: 365
  relative_file_paths:
  - wb_05.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 61983333333
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 64
    topic_metadata:
      name: /fiducials
      offered_qos_profiles: []
      serialization_format: cdr
      type: lfd_msgs/msg/ObjectPoseArray
      type_description_hash: RIHS01_c188341bb8cc6e99489b8768c49e1446f5e7550511345d5959523a2ea753bd7e
  - message_count: 240
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 60
    topic_metadata:
      name: /lfd/active_arm
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/UInt8
      type_description_hash: RIHS01_6138bd83d8c3569cb80a667db03cfc1629f529fee79d944c39c34e352e72f010
  - message_count: 1
    topic_metadata:
      name: /lfd/demonstration
      offered_qos_profiles: []
      serialization_format: cdr
      type: lfd_msgs/msg/Demonstration
      type_description_hash: RIHS01_ad2f1a0e1a6a559499e2650ada3668ad978bbac30b689a7c51805db09938e81b
  version: 9
