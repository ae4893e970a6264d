"""The loop: the fused loop, the scheduler (the only owner of the loop), safety limits, real time,
run assembly and offline replay."""
