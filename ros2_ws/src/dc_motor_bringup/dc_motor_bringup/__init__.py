"""Bring-up and tools of the DC motor graph, on top of the simulator, estimator and controller.

- :mod:`dc_motor_bringup.bringup`: the closed loop started as ``ros2 run`` would, recorded;
  its plan (:mod:`dc_motor_bringup.graph_plan`, also the launch file's), its node processes
  (:mod:`dc_motor_bringup.processes`) and the checks of the run
  (:mod:`dc_motor_bringup.run_monitor`);
- :mod:`dc_motor_bringup.recorder`: the rosbag2 recorder (raw CDR, MCAP or sqlite3), with the
  graph's topics and their QoS (:mod:`dc_motor_bringup.bag_topics`) and the recovery of a
  killed recorder's bag (:mod:`dc_motor_bringup.bag_recovery`);
- :mod:`dc_motor_bringup.review`: the paper's figures and the metrics of a bag, read by
  :mod:`dc_motor_bringup.bag_reader`, computed by :mod:`dc_motor_bringup.review_metrics` and
  drawn by :mod:`dc_motor_bringup.review_figures`;
- :mod:`dc_motor_bringup.recording`: recordings of a real drive (bag, MAT, CSV), and their
  conversion to a bag of the graph's topics; the validated record and its conventions
  (:mod:`dc_motor_bringup.record`) and the MAT and CSV readers
  (:mod:`dc_motor_bringup.recording_files`);
- :mod:`dc_motor_bringup.player`: a recording played to a running graph;
- :mod:`dc_motor_bringup.identify`: the estimator core run offline over a recording;
- :mod:`dc_motor_bringup.open_loop`: the simulator answered by a scripted voltage.
"""
