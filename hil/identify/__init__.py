"""Identification procedures on any rig (thesis 3.1, 3.2.1) and the analysis of sensor noise."""
