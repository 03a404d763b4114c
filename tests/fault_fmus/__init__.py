"""Sources of the fault-injection FMUs and helpers shared by test_errors.py and test_faults.py."""
