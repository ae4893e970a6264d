"""From raw signals to estimates (pure): the accelerometer array's kinematics, sensing, the Kalman
filter and its analysis."""
