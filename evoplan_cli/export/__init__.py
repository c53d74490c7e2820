"""Export of executed trajectories for other tools (ROS ``trajectory_msgs/JointTrajectory``)."""
