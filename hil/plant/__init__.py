"""The software plant's physics (pure): the gimbal dynamics kernels, the plant model and tabulated
base motion."""
