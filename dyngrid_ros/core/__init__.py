"""
The ROS-free core: the update rules, the sonar model, the grid and the mapper pipeline.

Also the compiled kernels and the avoider's VFH+ planner. Nothing here imports
ROS, the bag libraries, the simulator, the evaluation or the tools.
"""
