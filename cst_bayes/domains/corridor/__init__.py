"""The uBot corridor task (Section 6, Figure 12, Table 1 of the paper) simulated in pybullet."""
