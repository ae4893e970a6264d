"""The rig's channel counts (no imports: the rig-file schema reads them without the interface's
numpy)."""

N_ACCEL_CHANNELS = 12
N_GYROS = 3
N_ENCODERS = 2
AXES = ("az", "el")
