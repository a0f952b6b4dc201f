rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  relative_file_paths:
  - ta_corr_01.mcap
  duration:
    nanoseconds: 56900000000
  starting_time:
    nanoseconds_since_epoch: 3562500000
  message_count: 1145
  topics_with_message_count:
  - topic_metadata:
      name: /fiducials
      type: lfd_msgs/msg/ObjectPoseArray
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_c188341bb8cc6e99489b8768c49e1446f5e7550511345d5959523a2ea753bd7e
    message_count: 287
  - topic_metadata:
      name: /joint_states
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 569
  - topic_metadata:
      name: /lfd/active_arm
      type: std_msgs/msg/UInt8
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_6138bd83d8c3569cb80a667db03cfc1629f529fee79d944c39c34e352e72f010
    message_count: 288
  - topic_metadata:
      name: /lfd/demonstration
      type: lfd_msgs/msg/Demonstration
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_ad2f1a0e1a6a559499e2650ada3668ad978bbac30b689a7c51805db09938e81b
    message_count: 1
  compression_format: ''
  compression_mode: ''
  files:
  - path: ta_corr_01.mcap
    starting_time:
      nanoseconds_since_epoch: 3562500000
    duration:
      nanoseconds: 56900000000
    message_count: 1145
  custom_data:
    lfd.demo_id: ta_corr_01
    lfd.task_name: table_assembly
    lfd.rate_hz: '10.0'
    lfd.smoothing: savgol
    lfd.initial_arm: '0'
    lfd.start_ns: '3641666667'
    lfd.is_correction: 'true'
    lfd.object_ids: tabletop,leg
    lfd.state: complete
  ros_distro: jazzy
