"""The settings of the session's tiny synthetic data set (conftest.py's ``synth_dir``)."""

SIZE = (64, 212)  # small render size: SGBM still gets a 32-disparity range (12% of 212 px)
COUNT = 4
SEED = 7
