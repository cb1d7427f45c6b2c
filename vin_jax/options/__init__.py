"""The grid world's 16 two-step options (paper section 2.7) and their expert's imitation data."""
