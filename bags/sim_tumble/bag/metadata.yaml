rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 215540000000
  starting_time:
    nanoseconds_since_epoch: 1765000000020000000
  message_count: 10778
  topics_with_message_count:
  - topic_metadata:
      name: /imu/raw_frame
      type: calib_interfaces/msg/RawFrame
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 10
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
      type_description_hash: RIHS01_803b71419465c0982f0b2778bd42e34fafebf31435cd821e60c9ee56bf957a3f
    message_count: 10778
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - bag_0.mcap
  files:
  - path: bag_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000020000000
    duration:
      nanoseconds: 215540000000
    message_count: 10778
  custom_data: null
  ros_distro: jazzy
