"""sim_harness package."""
